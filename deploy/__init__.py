"""Running the controller on real robots: the onboard agent and the hardware it opens.

:mod:`.agent` is one robot's real-time loop around :func:`commsnav.core.control.controller.step`
(the same step the simulator runs); :mod:`.hardware` opens the radio, motor controller and
pose source named on the command line, or an emulated team for a dry run.

Import rule: ``commsnav.deploy`` may import ``core``, ``drivers`` and ``runlog``, never ``cli``.
"""
