"""ORM rows (SQLAlchemy 2 typed mapping), one module per concept. Rows only: conversions live in
service/convert.py. Importing this package registers every row on the shared ``Base``.

Times are naive UTC datetimes (the server clock).
"""

from db.tables.base import NAME_LEN, NAMING, Base
from db.tables.beliefs import BeliefRow
from db.tables.experiments import ExperimentCaseRow, ExperimentRow
from db.tables.models import (
    ActionRow,
    AspectRow,
    CalibrationRow,
    EdgeRow,
    JacobianRow,
    ModelRow,
    ObservationRow,
)
from db.tables.trials import TrialImageRow, TrialRow, TrialVideoRow

__all__ = [
    "NAME_LEN",
    "NAMING",
    "ActionRow",
    "AspectRow",
    "Base",
    "BeliefRow",
    "CalibrationRow",
    "EdgeRow",
    "ExperimentCaseRow",
    "ExperimentRow",
    "JacobianRow",
    "ModelRow",
    "ObservationRow",
    "TrialImageRow",
    "TrialRow",
    "TrialVideoRow",
]
