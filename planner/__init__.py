"""auv-sandbox planner library: MPC-FMCBF on fast-marching fields (Tian & Chen, 2025).

Pure numpy / scikit-fmm / casadi; knows nothing of the web.
"""

__version__ = "0.1.0"
