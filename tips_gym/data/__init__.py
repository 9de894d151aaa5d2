"""Layer 2, recorded data: episode files of a run and Minari datasets."""
