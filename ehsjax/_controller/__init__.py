from ._backstepping import Backstepping as Backstepping
from ._base import AbstractController as AbstractController
from ._pid import PID as PID
from ._proposed import Proposed as Proposed
from ._proposed import paper_bases as paper_bases
from ._proposed import paper_proposed as paper_proposed
