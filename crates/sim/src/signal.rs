//! Input and external-torque signal sources (being written).
