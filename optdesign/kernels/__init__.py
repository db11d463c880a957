"""Per-pose kernels of a robot: the CasADi functions of one pose and their compiled forms.

Every numeric method reads a pose through its weighted Jacobian and that Jacobian's
derivatives: the NLP engine (:mod:`optdesign.solvers.nlp.engine`), the box searches of the
candidate methods and of ``evaluate``'s certificate (:class:`~.pose.PoseDerivatives`). The
functions (:mod:`.pose`) and their compiled libraries, built once per robot in the
background (:mod:`.compiled`), live here, below every method that uses them.
"""
