"""hns_core: the head-neck-spine model and its numerics (numpy, scipy, pinocchio only)."""
