"""Log analysis: a bag to time series, Table 1 metrics, and the paper's figures."""
