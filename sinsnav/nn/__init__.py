"""The paper's network (eq. 10-11): numpy inference (:mod:`.model`) and its application to a
solution where heading is unobservable (:mod:`.apply`). Training: :mod:`sinsnav.training`.

Importing this package never imports torch.
"""

from .model import NNModel, load_model

__all__ = ["NNModel", "load_model"]
