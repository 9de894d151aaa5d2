"""Layer 4, the paper's comparisons learnt from demonstrations: behavioural cloning and GAIL."""
