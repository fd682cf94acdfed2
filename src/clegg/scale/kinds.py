"""The names of the distributions of an uncertain parameter and of their parameters, without the
numerical package: a study file's ``[uncertainty]`` section is checked against them before
anything heavy is imported (``clegg.studyfile.schema``)."""
from __future__ import annotations

#: Parameters of each distribution kind, in order.
KINDS = {"normal": ("mean", "std"), "uniform": ("low", "high"), "lognormal": ("median", "sigma"),
         "fixed": ("value",)}
