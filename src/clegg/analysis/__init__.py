"""Frequency-domain analysis of a loop: describing functions, SIDF loop margins, the closed-loop
HOSIDF, H_beta stability and the quantization-degraded band. Imports only the model (the
top-level modules)."""
