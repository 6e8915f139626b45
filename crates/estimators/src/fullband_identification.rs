//! Full-band stiffness and damping identification (placeholder).
