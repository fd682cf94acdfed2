"""Design: the CgLp-PID design procedure (``cglp_pid``), time-regularization tuning
(``tuning``) and plant identification from measured data (``identify``). Imports the model and
``clegg.analysis``, ``clegg.simulation`` and ``clegg.scale``."""
