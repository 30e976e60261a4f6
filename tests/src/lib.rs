//! Host-simulated controller tests live in `tests/`.
