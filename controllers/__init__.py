"""auvsim control library: Laguerre CMPC, IMPC, NMPC, QP methods and observers (numpy, scipy, qpsolvers only)."""
