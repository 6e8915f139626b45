//! flexsense-sim
