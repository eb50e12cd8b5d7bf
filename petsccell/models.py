"""The model registry: -cell_model name -> model class."""
from .fragment1d import SimplifiedFragment
from .fragment1d_full import FullFragment

MODELS = {"simplified": SimplifiedFragment, "full": FullFragment}
