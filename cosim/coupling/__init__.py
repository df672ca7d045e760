"""The master algorithm: coupling schemes, accelerations and convergence measures.

The loop (``loop.py``) knows only protocols: a force-driven vehicle (``sides.py``), a
``bridge_solver.stepping.BridgeStepper``, a contact interface (``interface.py``), a scheme
(``schemes.py``) and, for the implicit scheme, an acceleration (``accel/``).
"""
