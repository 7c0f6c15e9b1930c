"""Clients of the core that run many simulations: the reproduction's sensitivity study
(sensitivity, verdict, report, investigate)."""
