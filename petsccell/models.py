"""The model registry: -cell_model name -> model class, the one list of configurations.

A new configuration is one model file and one line here.  ``model_class`` is where
-cell_model is validated (``params`` knows no models); ``build(P)`` makes the model of a
parameter set; the DAE of it (model + layout) is ``petsccell.dae.make``.  No PETSc.
"""
from .cell2d import Cell2D
from .cell2d_full import Cell2DFull
from .fragment1d import SimplifiedFragment
from .fragment1d_full import FullFragment
from .keller_segel import KellerSegelCell
from .params import ParamError

MODELS = {cls.name: cls for cls in (SimplifiedFragment, FullFragment, Cell2D, Cell2DFull, KellerSegelCell)}


def model_class(name):
    """The model class of configuration ``name``; ParamError (one line) if the registry has
    none of that name."""
    try:
        return MODELS[name]
    except KeyError:
        raise ParamError(f"-cell_model: '{name}' is not one of {', '.join(MODELS)}") from None


def build(P):
    """The model of the configuration ``P.model`` with parameters P."""
    return model_class(P.model)(P)
