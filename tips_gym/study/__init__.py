"""Layer 6, studies: the reproduction and its report, benchmarks, selection and user studies."""
