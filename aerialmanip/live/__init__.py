"""Live operation: the operator's command model and the paced session (issues 9 and 10).

Layer ``live``: imports stack, sim, model, dynamics, frames; never viz or cli.
Servers and browsers are imported only by the modules that run them.
"""
