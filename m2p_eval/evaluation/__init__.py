"""The paper's experiments and objective evaluation: train, generate and measure on a data set."""
