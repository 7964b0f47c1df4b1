"""THOR forward transition: FT-b trajectory optimisation (CasADi), lookup tables and FT sequencer.

* :mod:`.optimize` — Eq. (41) by multiple shooting (``solve_ftb``, ``mirror``);
* :mod:`.tables` — ``build_table``, ``FtTable`` (``rates(t, yaw_init)``, ``t_f(yaw_init)``,
  ``load``/``save``), ``TableError``;
* :mod:`.sequencer` — ``FtSequencer`` (HOVER -> FT_A -> FT_B -> CRUISE, ABORT) and
  ``FtFlightController`` (plug-in followers per phase);
* :mod:`.attitude`, :mod:`.authority` — conventions, q_f, rate bounds.

No rclpy here (docs/transition.md).
"""
