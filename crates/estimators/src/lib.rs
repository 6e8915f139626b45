//! flexsense-estimators
