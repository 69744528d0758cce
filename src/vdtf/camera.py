"""Cameras: where the volume is seen from (docs/design.md §2, "Sampling").

A :class:`Camera` is either *concrete* (built by :meth:`Camera.look_at`, in world units) or an
*orbit* about the volume's centre (built by :meth:`Camera.orbit`), which is placed once the volume
is known: :meth:`Camera.resolve` turns it into a concrete camera. Renderers call ``resolve``
themselves, so the same orbit camera can be used for many volumes.

Pixel ``(row, col)`` of an ``(H, W)`` image is row 0 at the top, like a numpy image. Its ray
passes through the pixel centre: in normalized device coordinates ``x = 2(col + ½)/W − 1`` and
``y = 1 − 2(row + ½)/H``. A perspective ray leaves the eye along
``normalize(f + x·tan(fov/2)·(W/H)·r + y·tan(fov/2)·u)`` (``fov`` is the vertical field of
view); an orthographic ray leaves ``eye + x·(height·W/H)/2·r + y·height/2·u`` along ``f``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .validation import (check_choice, check_instance, check_int, check_real, check_size,
                         check_vector3)

__all__ = ["Camera"]

#: The camera projections.
PROJECTIONS = ("perspective", "orthographic")

# Kept for vdtf.gl.renderer, which still imports it: the public check is
# vdtf.validation.check_size.
_size = check_size


def _unit(v):
    """``v / |v|`` for a finite non-zero vector, without overflow for huge components."""
    v = v / np.max(np.abs(v))
    return v / np.linalg.norm(v)


class Camera:
    """A pinhole (perspective) or orthographic camera.

    Build one with :meth:`look_at` (world units) or :meth:`orbit` (angles about the volume's
    centre). The constructor is not meant to be called directly.

    Attributes
    ----------
    projection : {"perspective", "orthographic"}
    size : tuple of int
        ``(width, height)`` in pixels.
    fov : float
        Vertical field of view in degrees (perspective).
    height : float or None
        Height of the orthographic view in world units (``None``: frame the volume).
    eye, target, up : ndarray or None
        World-space placement of a concrete camera (``None`` for an unresolved orbit).
    """

    def __init__(self, *, projection, size, fov, height=None, eye=None, target=None, up=None,
                 azimuth=None, elevation=None, distance=None):
        self.projection = check_choice(projection, "projection", PROJECTIONS)
        self.size = check_size(size)
        self.fov = check_real(fov, "fov", gt=0.0, lt=180.0, unit=" of degrees")
        self.height = check_real(height, "height", gt=0.0, allow_none=True)
        self.azimuth = azimuth
        self.elevation = elevation
        self.distance = distance
        if eye is None:
            self.eye = self.target = self.up = None
            return
        self.eye = check_vector3(eye, "eye")
        self.target = check_vector3(target, "target")
        up = check_vector3(up, "up")
        with np.errstate(over="ignore"):
            f = self.target - self.eye
        if not np.all(np.isfinite(f)):
            raise ValueError(f"eye {self.eye.tolist()} and target {self.target.tolist()} are "
                             "too far apart: their distance overflows float64")
        if not np.any(f):
            raise ValueError(f"eye and target must differ, both are {self.eye.tolist()}")
        f = _unit(f)
        if not np.any(up):
            raise ValueError("up must be a non-zero vector, got (0, 0, 0)")
        r = np.cross(f, _unit(up))
        rn = np.linalg.norm(r)
        if rn < 1e-9:
            raise ValueError(f"up {up.tolist()} is parallel to the view direction {f.tolist()} "
                             f"(from eye {self.eye.tolist()} to target {self.target.tolist()}); "
                             "choose another up vector")
        r = r / rn
        self.up = np.cross(r, f)
        self._forward = f
        self._right = r

    # ------------------------------------------------------------------ construction
    @classmethod
    def look_at(cls, eye, target, up=(0, 0, 1), projection="orthographic", height=None, fov=30,
                size=(256, 256)):
        """A camera at ``eye`` looking at ``target`` (world units).

        Parameters
        ----------
        eye, target : array_like, shape (3,)
            Positions ``(x, y, z)`` in world units.
        up : array_like, shape (3,)
            Approximate up direction; it is made orthogonal to the view direction.
        projection : {"orthographic", "perspective"}
        height : float, optional
            Height of the orthographic view in world units; ``None`` frames the whole volume
            when the camera is resolved against it.
        fov : float
            Vertical field of view in degrees, for perspective.
        size : (int, int)
            ``(width, height)`` of the image in pixels.

        Examples
        --------
        >>> cam = Camera.look_at((0, -100, 0), (0, 0, 0), size=(64, 32))
        >>> cam.forward
        array([0., 1., 0.])
        """
        return cls(projection=projection, size=size, fov=fov, height=height, eye=eye,
                   target=target, up=up)

    @classmethod
    def orbit(cls, azimuth=30, elevation=20, distance=None, projection="perspective", fov=30,
              size=(256, 256), height=None):
        """A camera on a sphere about the volume's centre, looking at the centre.

        The eye sits at ``centre + distance·(cos e·cos a, cos e·sin a, sin e)`` for azimuth ``a``
        and elevation ``e`` (degrees); world ``z`` is up at ``e = 0`` and the up vector turns
        with the elevation, so straight-down views are well defined.

        Parameters
        ----------
        azimuth, elevation : float
            Degrees.
        distance : float, optional
            Distance from the centre in world units. ``None`` frames the whole volume: for
            perspective the bounding sphere just fits the narrower field of view; for
            orthographic the eye sits outside the bounding sphere and ``height`` frames it.
        projection : {"perspective", "orthographic"}
        fov : float
            Vertical field of view in degrees (perspective).
        size : (int, int)
            ``(width, height)`` in pixels.
        height : float, optional
            Orthographic view height in world units (``None``: frame the volume).

        Examples
        --------
        >>> import numpy as np, vdtf
        >>> vol = vdtf.Volume(np.zeros((2, 2, 2), np.uint8))
        >>> cam = Camera.orbit(azimuth=0, elevation=0, size=(8, 8)).resolve(vol)
        >>> np.round(cam.forward, 12) + 0.0
        array([-1.,  0.,  0.])
        """
        az = check_real(azimuth, "azimuth", unit=" of degrees")
        el = check_real(elevation, "elevation", unit=" of degrees")
        distance = check_real(distance, "distance", gt=0.0, allow_none=True)
        return cls(projection=projection, size=size, fov=fov, height=height, azimuth=az,
                   elevation=el, distance=distance)

    @classmethod
    def sphere(cls, n, *, distance=None, projection="perspective", fov=30, size=(256, 256),
               height=None):
        """``n`` orbit cameras spread evenly over the sphere about the volume (a Fibonacci sphere).

        View ``i`` sits at height ``z_i = 1 − (2i + 1)/n`` on the unit sphere (elevation
        ``asin z_i``) and azimuth ``i·Δ`` with the golden angle ``Δ = 180°·(3 − √5)``: the points
        cover the sphere with near-equal areas for any ``n``, so a mean over these views weighs
        every direction alike (several views, as in Ruiz et al. 2011's viewpoint channel).

        Parameters
        ----------
        n : int
            Number of views, 1 to 4096.
        distance, projection, fov, size, height
            As for :meth:`orbit`, the same for every view.

        Returns
        -------
        list of Camera
            ``n`` orbit cameras, from the top (``z`` near 1) down.

        Examples
        --------
        >>> cams = Camera.sphere(4, size=(8, 8))
        >>> [round(c.elevation, 1) for c in cams]
        [48.6, 14.5, -14.5, -48.6]
        """
        n = check_int(n, "n (the number of views)", minimum=1, maximum=4096)
        golden = 180.0 * (3.0 - math.sqrt(5.0))
        cams = []
        for i in range(n):
            z = 1.0 - (2.0 * i + 1.0) / n
            elevation = math.degrees(math.asin(z))
            azimuth = (i * golden) % 360.0
            cams.append(cls.orbit(azimuth=azimuth, elevation=elevation, distance=distance,
                                  projection=projection, fov=fov, size=size, height=height))
        return cams

    @property
    def is_orbit(self) -> bool:
        """True for an orbit camera that has not been placed yet."""
        return self.eye is None

    def resolve(self, volume) -> "Camera":
        """The concrete camera for ``volume`` (orbit placement, ``height=None`` framing).

        A concrete camera with a given height is returned unchanged.
        """
        lo, hi = (np.asarray(b, dtype=np.float64) for b in volume.bounds)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-12)
        w, h = self.size
        aspect = w / h
        height = self.height
        if height is None:
            height = 2.0 * radius * max(1.0, 1.0 / aspect)
        if not self.is_orbit:
            if self.projection == "orthographic" and self.height is None:
                return self._replace(height=height)
            return self
        a = math.radians(self.azimuth)
        e = math.radians(self.elevation)
        direction = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
        distance = self.distance
        if distance is None:
            if self.projection == "perspective":
                half_v = math.radians(self.fov) / 2.0
                half_h = math.atan(math.tan(half_v) * aspect)
                distance = radius / math.sin(min(half_v, half_h))
            else:
                distance = 2.0 * radius
        eye = centre + distance * direction
        return Camera(projection=self.projection, size=self.size, fov=self.fov,
                      height=height if self.projection == "orthographic" else self.height,
                      eye=eye, target=centre, up=up)

    def _replace(self, **changes):
        kw = dict(projection=self.projection, size=self.size, fov=self.fov, height=self.height,
                  eye=self.eye, target=self.target, up=self.up, azimuth=self.azimuth,
                  elevation=self.elevation, distance=self.distance)
        kw.update(changes)
        return Camera(**kw)

    def with_size(self, size) -> "Camera":
        """The same camera with another image size ``(width, height)``."""
        return self._replace(size=size)

    # ------------------------------------------------------------------ geometry
    def _need_concrete(self):
        if self.is_orbit:
            raise ValueError("this orbit camera is not placed yet: call camera.resolve(volume)")

    @property
    def forward(self) -> np.ndarray:
        """Unit view direction (world)."""
        self._need_concrete()
        return self._forward.copy()

    @property
    def right(self) -> np.ndarray:
        """Unit vector to the image's right (world)."""
        self._need_concrete()
        return self._right.copy()

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.size[0] / self.size[1]

    def pixel_ndc(self):
        """Normalized device coordinates ``(x, y)`` of the pixel centres, each ``(H, W)``."""
        w, h = self.size
        x = (2.0 * (np.arange(w) + 0.5) / w - 1.0)[None, :]
        y = (1.0 - 2.0 * (np.arange(h) + 0.5) / h)[:, None]
        return np.broadcast_to(x, (h, w)), np.broadcast_to(y, (h, w))

    def rays(self):
        """Ray origins and unit directions through every pixel centre, each ``(H, W, 3)``.

        For perspective every origin is the eye; for orthographic the origins lie on the plane
        through the eye perpendicular to :attr:`forward`.
        """
        self._need_concrete()
        x, y = self.pixel_ndc()
        f, r, u = self._forward, self._right, self.up
        if self.projection == "perspective":
            t = math.tan(math.radians(self.fov) / 2.0)
            d = f + (x[..., None] * (t * self.aspect)) * r + (y[..., None] * t) * u
            d = d / np.linalg.norm(d, axis=-1, keepdims=True)
            o = np.broadcast_to(self.eye, d.shape)
            return o, d
        if self.height is None:
            raise ValueError("orthographic camera without height: call camera.resolve(volume)")
        hh = self.height / 2.0
        o = self.eye + (x[..., None] * (hh * self.aspect)) * r + (y[..., None] * hh) * u
        d = np.broadcast_to(f, o.shape)
        return o, d

    def view_matrix(self) -> np.ndarray:
        """4×4 world-to-eye matrix (OpenGL convention: the camera looks down −z)."""
        self._need_concrete()
        m = np.eye(4)
        m[0, :3] = self._right
        m[1, :3] = self.up
        m[2, :3] = -self._forward
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    def projection_matrix(self, near=0.01, far=1000.0) -> np.ndarray:
        """4×4 OpenGL projection matrix for the given clip distances."""
        near = check_real(near, "near", gt=0.0)
        far = check_real(far, "far", gt=0.0)
        if far <= near:
            raise ValueError(f"far must exceed near, got near={near}, far={far}")
        m = np.zeros((4, 4))
        if self.projection == "perspective":
            t = 1.0 / math.tan(math.radians(self.fov) / 2.0)
            m[0, 0] = t / self.aspect
            m[1, 1] = t
            m[2, 2] = -(far + near) / (far - near)
            m[2, 3] = -2.0 * far * near / (far - near)
            m[3, 2] = -1.0
        else:
            if self.height is None:
                raise ValueError("orthographic camera without height: call camera.resolve(volume)")
            hh = self.height / 2.0
            m[0, 0] = 1.0 / (hh * self.aspect)
            m[1, 1] = 1.0 / hh
            m[2, 2] = -2.0 / (far - near)
            m[2, 3] = -(far + near) / (far - near)
            m[3, 3] = 1.0
        return m

    # ------------------------------------------------------------------ misc
    def to_dict(self) -> dict:
        """A JSON-ready description (orbit parameters or placement)."""
        d = {"projection": self.projection, "size": list(self.size), "fov": self.fov,
             "height": self.height}
        if self.is_orbit:
            d.update(azimuth=self.azimuth, elevation=self.elevation, distance=self.distance)
        else:
            d.update(eye=self.eye.tolist(), target=self.target.tolist(), up=self.up.tolist())
        return d

    @classmethod
    def from_dict(cls, d) -> "Camera":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : Mapping
            As written by :meth:`to_dict`: ``projection``, ``size``, ``fov``, ``height`` and
            either the orbit (``azimuth``, ``elevation``, ``distance``) or the placement
            (``eye``, ``target``, ``up``); a missing key takes the constructor's default.

        Returns
        -------
        Camera

        Raises
        ------
        TypeError
            If ``d`` is not a mapping, or a value has the wrong type (the message names it).
        ValueError
            If a key is unknown, orbit and placement keys are mixed, ``eye`` comes without
            ``target`` or the reverse, or a value is invalid (the message names the key).

        Examples
        --------
        >>> cam = Camera.orbit(45, 10, size=(32, 16))
        >>> Camera.from_dict(cam.to_dict()).to_dict() == cam.to_dict()
        True
        """
        check_instance(d, "d", Mapping, what="a dict as written by Camera.to_dict()")
        orbit, placement = {"azimuth", "elevation", "distance"}, {"eye", "target", "up"}
        allowed = orbit | placement | {"projection", "size", "fov", "height"}
        for key in d:
            if key not in allowed:
                raise ValueError(f"camera dict has unknown key {key!r} (expected keys "
                                 f"{sorted(allowed)})")
        d = dict(d)
        if orbit & set(d) and placement & set(d):
            raise ValueError(f"camera dict mixes orbit keys {sorted(orbit & set(d))} with "
                             f"placement keys {sorted(placement & set(d))}; give one or the other")
        if placement & set(d):
            for key in ("eye", "target"):
                if key not in d:
                    raise ValueError(f"camera dict has {sorted(placement & set(d))} but no "
                                     f"{key!r}: a placed camera needs both 'eye' and 'target'")
        if "eye" in d:
            return cls.look_at(d["eye"], d["target"], up=d.get("up", (0, 0, 1)),
                               projection=d.get("projection", "orthographic"),
                               height=d.get("height"), fov=d.get("fov", 30),
                               size=d.get("size", (256, 256)))
        return cls.orbit(azimuth=d.get("azimuth", 30), elevation=d.get("elevation", 20),
                         distance=d.get("distance"), projection=d.get("projection", "perspective"),
                         fov=d.get("fov", 30), size=d.get("size", (256, 256)),
                         height=d.get("height"))

    def __repr__(self):
        if self.is_orbit:
            return (f"Camera.orbit(azimuth={self.azimuth}, elevation={self.elevation}, "
                    f"distance={self.distance}, projection={self.projection!r}, size={self.size})")
        return (f"Camera.look_at(eye={self.eye.tolist()}, target={self.target.tolist()}, "
                f"projection={self.projection!r}, size={self.size})")
