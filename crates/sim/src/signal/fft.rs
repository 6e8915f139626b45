//! A small in-place radix-2 complex FFT (used once, to precompute band-limited noise).
