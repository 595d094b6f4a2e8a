"""The outline fit of one aircraft from one start pose, and whether it is to be trusted: the
fitting half of :class:`patriot.pipelines.outline.OutlineRefiner` (the search over the starts is
:mod:`patriot.pipelines.outline_search`; the settings in :mod:`patriot.pipelines.outline_config`).

A fit (:func:`patriot.geometry.outline.fit_outline`) moves the aircraft's outline model from its
start until the model's edge points meet the image edges in every view. It is trusted where
enough of the outline lies on edges (:meth:`OutlineFitting.supported`), it stayed near its start
and its covariance is finite; a trusted fit is fitted again with the model's length and span
scales free, kept where the airframe is a few percent off its model
(:meth:`OutlineFitting._with_scales`). A fit whose median residual tells a wrong shape is
``mismatched``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from functools import lru_cache

import numpy as np

from patriot.assets import WINGS
from patriot.geometry.outline import OutlineFit, OutlineModel, OutlineView, fit_outline, mesh_edge_points
from patriot.pipelines.outline_config import OutlineConfig
from patriot.records import DeckPose, wrap_rad


@lru_cache(maxsize=16)
def outline_model(class_name: str, wings: str) -> OutlineModel:
    """The outline model of an aircraft type with its wings ``spread`` or ``folded``."""
    from patriot.synth.meshes import asset_mesh

    triangles = asset_mesh(class_name, wings).positions.astype(float).reshape(-1, 3, 3)
    return OutlineModel(triangles, mesh_edge_points(triangles))


def pose_tuple(pose: DeckPose) -> tuple[float, float, float]:
    """A pose's (x m, y m, yaw rad), as the fit takes its start."""
    return (pose.x, pose.y, math.radians(pose.yaw_deg or 0.0))


# The outline model to fit for a pose with a wing state: by default its type's nominal mesh.
ModelSource = Callable[[DeckPose, str], OutlineModel]


def nominal_model(pose: DeckPose, wings: str) -> OutlineModel:
    """The nominal mesh of the pose's aircraft type (:func:`outline_model`)."""
    return outline_model(pose.class_name, wings)


class OutlineFitting:
    """The fits of one aircraft from a start (module doc), for a refiner with a ``config`` and a
    ``models`` source."""

    config: OutlineConfig
    models: ModelSource

    def _refine_one(
        self, start: DeckPose, views: list[OutlineView], pose: DeckPose, scales: bool = True
    ) -> tuple[DeckPose, int] | None:
        """``pose`` refined from ``start`` and its fit's edge points within 1 px, or None where no
        fit is trusted. A pose without ``wings`` (the encdec pipeline's) tries both wing
        models and keeps the fit with more edge points within 1 px. ``scales``: the fits may run
        the scale fit (:meth:`_trusted_fit`)."""
        if not views:
            return None
        known = pose.wings
        trusted = [
            (fit, wings)
            for wings in ([str(known)] if known else list(WINGS))
            if (fit := self._trusted_fit(start, views, wings, scales)) is not None
        ]
        if not trusted:
            return None
        fit, wings = max(trusted, key=lambda item: item[0].inliers)
        refined = replace(
            pose,
            x=fit.x,
            y=fit.y,
            yaw_deg=math.degrees(wrap_rad(fit.yaw)),
            covariance=fit.covariance * self.config.covariance_inflation,
            wings=wings,
            outline_px=round(fit.rms_px, 3),
            outline_median_px=round(fit.median_px, 3),
            outline_points=fit.points,
            outline_scales=(
                None
                if fit.scale_covariance is None
                else (round(fit.length_scale, 4), round(fit.span_scale, 4))
            ),
        )
        return refined, fit.inliers

    def _mismatched(self, refined: DeckPose) -> bool:
        """Whether a refined pose's fit is of a model that is not the aircraft's shape: its median
        point-to-edge distance over ``max_median_residual_px`` (the config's module doc, Shape).
        The disagreement with the keypoint pose beyond its covariance does not tell a wrong shape:
        the keypoint model is off by as much as the mesh, so a matching mesh's fit sits as many σ
        from the keypoint pose as a mismatched one's."""
        limit = self.config.max_median_residual_px
        median = refined.outline_median_px
        return limit is not None and median is not None and float(median) > limit

    @staticmethod
    def _fallback(pose: DeckPose, refined: DeckPose) -> DeckPose:
        """The keypoint pose, marked ``outline = "mismatch"`` with the rejected fit's median
        point-to-edge distance (px)."""
        return replace(pose, outline="mismatch", outline_median_px=refined.outline_median_px)

    def supported(self, fit: OutlineFit) -> bool:
        """Enough of the outline on edges: ``min_points`` found and ``min_inlier_fraction`` within
        1 px, or ``min_supported_inliers`` points within 1 px at ``min_supported_fraction`` (a far
        camera among the views pulls the fraction down while the near ones hold hundreds)."""
        cfg = self.config
        if fit.points < cfg.min_points:
            return False
        return fit.inlier_fraction >= cfg.min_inlier_fraction or (
            fit.inlier_fraction >= cfg.min_supported_fraction and fit.inliers >= cfg.min_supported_inliers
        )

    def _trusted_fit(
        self, start: DeckPose, views: list[OutlineView], wings: str, scales: bool = True
    ) -> OutlineFit | None:
        """The fit from ``start`` with the ``wings`` model, or None where it is not to be trusted;
        with ``scales``, its scales fitted where :meth:`_with_scales` finds the airframe off the
        model."""
        cfg = self.config
        model = self.models(start, wings)
        fit = fit_outline(model, pose_tuple(start), views, search_px=cfg.search_px, min_edge=cfg.min_edge)
        if (
            fit is not None
            and fit.points >= cfg.min_points
            and not self.supported(fit)
            and fit.inlier_fraction >= cfg.polish_from_fraction
        ):  # on its way but not there (a start ~30° off): one more search schedule from where it ended
            again = fit_outline(
                model, (fit.x, fit.y, fit.yaw), views, search_px=cfg.search_px, min_edge=cfg.min_edge
            )
            fit = again if again is not None and again.inliers > fit.inliers else fit
        if fit is None or not self.supported(fit) or not self._near_start(fit, start):
            return None
        if not np.all(np.isfinite(fit.covariance)):
            return None
        return self._with_scales(fit, start, views, model) if scales else fit

    def _near_start(self, fit: OutlineFit, start: DeckPose) -> bool:
        """A fit within ``max_shift_m`` and ``max_turn_deg`` of its start."""
        cfg = self.config
        turn = math.degrees(abs(wrap_rad(fit.yaw - math.radians(start.yaw_deg or 0.0))))
        return math.hypot(fit.x - start.x, fit.y - start.y) <= cfg.max_shift_m and turn <= cfg.max_turn_deg

    def _with_scales(
        self, fit: OutlineFit, start: DeckPose, views: list[OutlineView], model: OutlineModel
    ) -> OutlineFit:
        """The trusted fit ``fit`` of the model at its own scales, or where the scale fit is on
        (``scale_prior_sigma``) and finds the airframe off the model, the fit of the pose with the
        model's length and span scales from where ``fit`` ended (``scale_search_px``): kept where
        it is supported, near the start, and the larger departure of its scales from 1 lies
        within [``min_scale_departure``, ``max_scale_departure``] (config module doc: Shape)."""
        cfg = self.config
        prior = cfg.scale_prior()
        if prior is None:
            return fit
        scaled = fit_outline(
            model,
            (fit.x, fit.y, fit.yaw),
            views,
            search_px=cfg.scale_search_px,
            min_edge=cfg.min_edge,
            scale_prior=prior,
        )
        if (
            scaled is None
            or not self.supported(scaled)
            or not self._near_start(scaled, start)
            or not np.all(np.isfinite(scaled.covariance))
        ):
            return fit
        departure = max(abs(scaled.length_scale - 1.0), abs(scaled.span_scale - 1.0))
        return scaled if cfg.min_scale_departure <= departure <= cfg.max_scale_departure else fit
