"""Training: the config (`config`), one device's pure training functions (`trainer`), the
choice between one device and data-parallel devices (`make`), per-call metrics
(`metrics`) and the impure loop around them (`loop`)."""
