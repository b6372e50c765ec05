"""Drawing: the pygame renderer (``render``) and the paper's matplotlib figures (``plots``)."""
