"""The batched core (``Core``) and ``simulate()``: the paper's closed loops, integrated."""
