//! Sensor models (being written).
