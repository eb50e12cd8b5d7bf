"""A small 2-D test model on the core: every stencil offset of a width-2 box, a
non-periodic dim with masked edges, a periodic dim, a global unknown with a dense row and
column.  Used to check the DMDA layout (index maps, ghosts, natural order) against
``layout.ArrayState`` on 1 and 2 ranks."""
import numpy as np

from petsccell import ad
from petsccell.fields import Field, Global, Observable
from petsccell.layout import Grid2D
from petsccell.model import Model


class Toy2D(Model):
    name = "toy2d"
    FIELDS = (Field("a", "1", "a diffusing scalar"),
              Field("b", "1", "an algebraic scalar", kind="algebraic"))
    GLOBALS = (Global("G", "1", "a global unknown"),)
    OBSERVABLES = (Observable("G", "1", "the global"),)
    headline = "G"

    def __init__(self, shape=(6, 8)):
        super().__init__(None)
        self.shape = shape

    def grid(self):
        return Grid2D(shape=self.shape, periodic=(False, True), stencil_width=2)

    def residual(self, t, U, Ud):
        I, J = U.index
        N0 = self.shape[0]
        a, b = U.C("a"), U.C("b")
        acc = 0.0
        w = 0.1
        for di in (-2, -1, 0, 1, 2):            # every offset of the box (a test, not a model)
            for dj in (-2, -1, 0, 1, 2):
                ok = (I + di >= 0) & (I + di < N0)
                nb = U.C("a", (di, dj)) * U.C("b", (di, dj))
                acc = acc + ad.where(ok, w * (1.0 + 0.1 * di + 0.01 * dj) * ad.sin(nb), 0.0)
        G = U.G("G")
        ra = Ud.C("a") - acc + G * a * a + 0.3 * (J == 0)
        rb = b - ad.exp(0.2 * a) + 0.1 * G
        grow = a * b + 0.01 * G * G
        return {"a": ra, "b": rb}, {"G": grow}

    def initial_fields(self):
        n0, n1 = self.shape
        i, j = np.meshgrid(np.arange(n0), np.arange(n1), indexing="ij")
        return {"a": 0.5 + 0.1 * np.sin(i + 2 * j), "b": 1.0 + 0.05 * np.cos(3 * i - j)}, {"G": 0.2}

    def field_scales(self):
        return {"a": 1.0, "b": 1.0, "G": 1.0}

    def weights(self, U):
        return np.ones(U.shape)

    def observables(self, f, g):
        return {"G": g["G"]}


def random_fields(shape, seed=0):
    rng = np.random.default_rng(seed)
    f = {"a": 0.5 + 0.3 * rng.uniform(-1, 1, shape), "b": 1.0 + 0.3 * rng.uniform(-1, 1, shape)}
    fd = {"a": rng.uniform(-1, 1, shape), "b": rng.uniform(-1, 1, shape)}
    return f, fd, {"G": 0.37}, {"G": -0.2}
