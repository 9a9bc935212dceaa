"""One script per study of docs/: each reproduces that page's figures and tables."""
