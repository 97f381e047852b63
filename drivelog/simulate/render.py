"""A vectorised stereo renderer: textured walls, floor, ceiling or sky, and billboard sprites.

Both eyes are drawn side by side into one ``H x 2W`` BGR buffer, so every step runs once a frame:

1. floor and ceiling: each is a plane, so its image is a homography of its texture
   (`cv2.warpPerspective`, bilinear; the rows beyond ``MIP_DISTANCE_M`` read a 4x smaller copy);
   outdoors the sky is a cylindrical panorama looked up by column angle;
2. distance shading of floor and ceiling: a constant per-row map (a row is a distance);
3. walls: every wall segment is projected to a span of columns with 1/depth linear across it
   (a planar wall), all spans of both eyes are resolved against a per-column depth buffer at once
   (`np.maximum.at`), then each column's hit, depth and texture column are computed exactly;
   the texture columns are gathered into a ``2W x TEX_ROWS`` image, shaded by depth, and
   `cv2.remap` stretches each one over its column (nearest texel; rows outside the wall are left
   as they are);
4. sprites, far to near, each tested per column against the wall depth (and drawn above a wall's
   top, so trees show over a fence).

No Python loop runs per pixel or per column; the loops are over sprites in view (a few dozen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.simulate.scene import TEX_PER_M, TEX_ROWS

if TYPE_CHECKING:
    from drivelog.contracts.drive_log import CameraModel
    from drivelog.simulate.scene import PlaneTexture, Scene, Sprites

NEAR_M: Final = 0.03
MIP_DISTANCE_M: Final = 3.5  # floor rows farther than this sample the 4x smaller texture
MAX_FLOOR_M: Final = 60.0
WALL_MIP_FOOTPRINT: Final = 1.8  # texels a pixel covers beyond which walls sample the blurred copy
SPRITE_MIN_PX: Final = 2.0
SPRITE_SHADE_MIN: Final = 0.96  # sprites lit brighter than this are drawn unshaded
RESIZE_CACHE_SIZE: Final = 4096
SHADE_ONE: Final = 128.0  # shading factors are 8-bit with this as 1 (room for gains up to 2)


@dataclass(frozen=True, slots=True)
class Pose:
    """The stereo rig: the midpoint between the eyes, its heading, and the horizon shift."""

    x_m: float
    y_m: float
    yaw_rad: float  # counter-clockwise from +x (east)
    pitch_px: float = 0.0  # horizon shift in rows (+ = the horizon moves down)


class Renderer:
    """Render stereo frames of one scene with one camera; buffers are reused between frames."""

    def __init__(
        self, scene: Scene, camera: CameraModel, *, baseline_m: float, eyes: int = 2
    ) -> None:
        """``eyes`` 2: a stereo pair ``baseline_m`` apart; 1: one camera at the rig's midpoint
        (the buffer is then ``H x W``). OpenCV's thread count is the caller's to set (one thread
        draws these small frames fastest: `drivelog simulate` and the fleet's workers set it)."""
        if eyes not in {1, 2}:
            raise ValueError(f"a renderer draws 1 or 2 eyes, not {eyes}")
        self.scene = scene
        self.camera = camera
        self.baseline_m = baseline_m if eyes == 2 else 0.0
        self.eyes = eyes
        w, h = camera.width, camera.height
        self.width, self.height = w, h
        wn = eyes * w
        self.camx = (np.arange(w, dtype=np.float64) + 0.5 - camera.cx) / camera.fx
        self.camx2 = np.concatenate([self.camx] * eyes)
        self.frame = np.zeros((h, wn, 3), dtype=np.uint8)
        self.mapx = np.empty((h, wn), dtype=np.float32)
        self.mapy = np.ascontiguousarray(np.broadcast_to(np.arange(wn, dtype=np.float32), (h, wn)))
        self.rows = np.arange(h, dtype=np.float32)[:, None]
        self.wallcols = np.empty((wn, TEX_ROWS, 3), dtype=np.uint8)
        self._shade_buf = np.empty((wn, TEX_ROWS * 3), dtype=np.uint8)
        self.wall_depth = np.full(wn, np.inf)  # per column of every eye
        self.wall_top_row = np.full(wn, np.inf)  # first row the wall covers (may be < 0)
        xa, ya, xb, yb = scene.walls.endpoints()
        self._seg = (xa, ya, xb, yb)
        fog = scene.fog_bgr
        self._fog = (float(fog[0]), float(fog[1]), float(fog[2]))
        # planes are drawn at half resolution (they are smooth) and scaled up bilinearly
        self._hw, self._hh = (w + 1) // 2, (h + 1) // 2
        self._half = np.zeros((self._hh, self._hw, 3), dtype=np.uint8)
        self._eye = np.zeros((h, w, 3), dtype=np.uint8)
        self._half_fog_rows = self._half_shade_rows()  # float per half row
        self._half_fog = np.empty_like(self._half)
        self._gains = (1.0, 1.0, 1.0)
        self._fog_gains: tuple[float, float, float] | None = None  # gains the fog map holds
        self._parts: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]] | None = None
        self._resize_cache: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}
        if scene.sky is not None:
            self._sky_mapx = np.empty((self._hh, self._hw), np.float32)
            self._sky_mapy = np.empty((self._hh, self._hw), np.float32)

    # -- shading -------------------------------------------------------------------------
    def shade(self, depth_m: np.ndarray | float) -> np.ndarray:
        """Brightness factor at a distance (falls off towards the scene's ambient level)."""
        d = np.asarray(depth_m, dtype=np.float64)
        ambient = self.scene.ambient
        return ambient + (1.0 - ambient) * np.exp(-d / self.scene.fog_distance_m)

    def _half_shade_rows(self) -> np.ndarray:
        """Distance shading of each half-resolution plane row (float, 1 = unshaded)."""
        cam, scene = self.camera, self.scene
        q = (np.arange(self._hh) + 0.5) * 2 - cam.cy  # full-resolution rows below the horizon
        factor = np.ones(self._hh)
        below = q > 1e-3
        factor[below] = self.shade(scene.camera_height_m * cam.fy / q[below])
        if scene.ceiling is not None:
            above = q < -1e-3
            lift = scene.ceiling.height_m - scene.camera_height_m
            factor[above] = self.shade(lift * cam.fy / -q[above])
        return factor

    # -- frame ---------------------------------------------------------------------------
    def eye_positions(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions (eyes, 2): left/right or the one camera, forward (2,), right (2,))."""
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        forward = np.array([c, s])
        right = np.array([s, -c])
        centre = np.array([pose.x_m, pose.y_m])
        if self.eyes == 1:
            return centre[None, :], forward, right
        half = self.baseline_m / 2
        return np.stack([centre - half * right, centre + half * right]), forward, right

    def render(
        self,
        pose: Pose,
        moving: Sprites | None = None,
        *,
        gains_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> np.ndarray:
        """Render one stereo frame; returns the reused ``H x 2W x 3`` BGR buffer.

        ``gains_bgr`` is the camera's exposure and white balance: folded into the shading
        multiplies every surface gets anyway, so it costs no pass over the frame.
        """
        import cv2

        eyes, forward, right = self.eye_positions(pose)
        if gains_bgr != self._fog_gains:
            self._gains = self._fog_gains = gains_bgr
            rows = np.clip(
                self._half_fog_rows[:, None] * np.asarray(gains_bgr)[None, :] * SHADE_ONE + 0.5,
                0,
                255,
            ).astype(np.uint8)
            cv2.resize(
                rows.reshape(self._hh, 1, 3),
                (self._hw, self._hh),
                dst=self._half_fog,
                interpolation=cv2.INTER_NEAREST,
            )
        cy = self.camera.cy + pose.pitch_px
        for e in range(self.eyes):
            self._draw_planes(e, eyes[e], forward, right, cy)
        self._draw_walls(eyes, forward, right, cy)
        self._draw_sprites(eyes, forward, right, cy, moving)
        return self.frame

    # -- planes --------------------------------------------------------------------------
    def _plane_matrix(
        self,
        plane: PlaneTexture,
        level: int,
        eye: np.ndarray,
        forward: np.ndarray,
        right: np.ndarray,
        *,
        lift_m: float,
        row0: int,
        sign: float,
        cy: float,
    ) -> np.ndarray:
        """Half-resolution dst (col, row - row0) -> texel of a plane ``lift_m`` from the camera.

        ``sign`` = +1 for the floor (rows below the horizon), -1 for a ceiling. With
        half-resolution intrinsics (fx/2, cx/2, ...), pixel centres line up with `cv2.resize`'s.
        """
        cam = self.camera
        fx, cx, fy = cam.fx / 2, cam.cx / 2, cam.fy / 2
        cyh = cy / 2
        s = plane.texel_m * (4**level)
        k = lift_m * fy
        # w = sign * (row + 0.5 - cy); X * w = Cx * w + k * f_x + (k / fx) * r_x * (col + 0.5 - cx)
        w_row = np.array([0.0, sign, sign * (row0 + 0.5 - cyh)])
        out = np.empty((3, 3))
        for axis, origin in ((0, plane.x0_m), (1, plane.y0_m)):
            c = eye[axis] - origin - 0.5 * s
            col_coeff = k / fx * right[axis]
            out[axis] = (
                c * w_row + np.array([col_coeff, 0.0, k * forward[axis] + col_coeff * (0.5 - cx)])
            ) / s
        out[2] = w_row
        return out

    def _warp(self, plane: PlaneTexture, level: int, matrix: np.ndarray, r0: int, r1: int) -> None:
        import cv2

        if r1 <= r0:
            return
        cv2.warpPerspective(
            plane.levels[level],
            matrix,
            (self._hw, r1 - r0),
            dst=self._half[r0:r1],
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=self._fog,
        )

    def _draw_planes(
        self, e: int, eye: np.ndarray, forward: np.ndarray, right: np.ndarray, cy: float
    ) -> None:
        """Floor and ceiling (or sky) of one eye, at half resolution, then scaled up."""
        import cv2

        cam, scene = self.camera, self.scene
        hh = self._hh
        fy = cam.fy / 2
        cyh = cy / 2
        horizon = min(max(math.ceil(cyh - 0.5), 0), hh)  # first half row below the horizon
        # floor: far rows are fog, then the 4x smaller texture, then the full one
        floor, lift = scene.floor, scene.camera_height_m
        far_row = min(max(math.ceil(cyh - 0.5 + lift * fy / MAX_FLOOR_M), horizon), hh)
        mip_row = min(max(math.ceil(cyh - 0.5 + lift * fy / MIP_DISTANCE_M), far_row), hh)
        self._half[horizon:far_row] = self._fog
        if len(floor.levels) > 1:
            m = self._plane_matrix(
                floor, 1, eye, forward, right, lift_m=lift, row0=far_row, sign=1.0, cy=cy
            )
            self._warp(floor, 1, m, far_row, mip_row)
        else:
            mip_row = far_row
        m = self._plane_matrix(
            floor, 0, eye, forward, right, lift_m=lift, row0=mip_row, sign=1.0, cy=cy
        )
        self._warp(floor, 0, m, mip_row, hh)
        if scene.ceiling is not None:
            plane = scene.ceiling
            up = plane.height_m - lift
            top_row = min(max(math.floor(cyh - 0.5 - up * fy / MAX_FLOOR_M), 0), horizon)
            self._half[top_row:horizon] = self._fog
            level = len(plane.levels) - 1
            m = self._plane_matrix(
                plane, level, eye, forward, right, lift_m=up, row0=0, sign=-1.0, cy=cy
            )
            self._warp(plane, level, m, 0, top_row)
        elif scene.sky is not None:
            self._draw_sky(forward, cy, horizon)
        cv2.multiply(self._half, self._half_fog, dst=self._half, scale=1.0 / SHADE_ONE)
        w = self.width
        # into a contiguous buffer, then copied: resizing into the strided eye view is slower
        cv2.resize(self._half, (w, self.height), dst=self._eye, interpolation=cv2.INTER_LINEAR)
        self.frame[:, e * w : (e + 1) * w] = self._eye

    def _draw_sky(self, forward: np.ndarray, cy: float, rows: int) -> None:
        import cv2

        sky = self.scene.sky
        assert sky is not None
        if rows <= 0:
            return
        cam = self.camera
        yaw = math.atan2(forward[1], forward[0])
        camx = (np.arange(self._hw) + 0.5) * 2 / cam.fx - cam.cx / cam.fx
        angles = yaw - np.arctan(camx)  # world angle of each column (left of centre = +)
        columns = sky.shape[1]
        mapx = np.mod(-angles / (2 * math.pi) * columns, columns).astype(np.float32)
        elevation = np.degrees(np.arctan((cy - (np.arange(rows) + 0.5) * 2) / cam.fy))
        mapy = (1.0 - elevation / self.scene.sky_top_deg) * (sky.shape[0] - 1)
        self._sky_mapx[:rows] = mapx[None, :]
        self._sky_mapy[:rows] = np.clip(mapy, 0, sky.shape[0] - 1).astype(np.float32)[:, None]
        cv2.remap(
            sky,
            self._sky_mapx[:rows],
            self._sky_mapy[:rows],
            cv2.INTER_LINEAR,
            dst=self._half[:rows],
            borderMode=cv2.BORDER_WRAP,
        )

    # -- walls ---------------------------------------------------------------------------
    def _spans(
        self, eyes: np.ndarray, forward: np.ndarray, right: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every visible (segment, eye) span as (segment per column, column, 1/depth).

        Columns index the side-by-side buffer (right eye + W). Both eyes at once: arrays are
        ``(2, segments)``.
        """
        walls = self.scene.walls
        xa, ya, xb, yb = self._seg
        cam = self.camera
        w = self.width
        px, py = eyes[:, 0:1], eyes[:, 1:2]
        own = np.where(walls.axis == 0, px, py)
        front = (own - walls.line_m) * walls.normal > 1e-9
        rxa, rya, rxb, ryb = xa - px, ya - py, xb - px, yb - py
        za = rxa * forward[0] + rya * forward[1]
        zb = rxb * forward[0] + ryb * forward[1]
        sa = rxa * right[0] + rya * right[1]
        sb = rxb * right[0] + ryb * right[1]
        keep = front & ((za > NEAR_M) | (zb > NEAR_M))
        eye_of, idx = np.nonzero(keep)
        if idx.size == 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, np.zeros(0)
        za, zb, sa, sb = za[keep], zb[keep], sa[keep], sb[keep]
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = np.where(za < NEAR_M, (NEAR_M - za) / (zb - za), 0.0)
            tb = np.where(zb < NEAR_M, (NEAR_M - zb) / (za - zb), 0.0)
        za, sa, zb, sb = (
            za + ta * (zb - za),
            sa + ta * (sb - sa),
            zb + tb * (za - zb),
            sb + tb * (sa - sb),
        )
        xa_px = cam.cx + cam.fx * sa / za
        xb_px = cam.cx + cam.fx * sb / zb
        c0 = np.clip(np.ceil(np.minimum(xa_px, xb_px) - 0.5), 0, w).astype(np.int64)
        c1 = np.clip(np.ceil(np.maximum(xa_px, xb_px) - 0.5), 0, w).astype(np.int64)
        counts = c1 - c0
        iza, izb = 1.0 / za, 1.0 / zb
        span = xb_px - xa_px
        span = np.where(np.abs(span) < 1e-9, 1e-9, span)
        beta = (izb - iza) / span
        alpha = iza - beta * (xa_px + eye_of * w)  # 1/depth at buffer column x: alpha + beta*x
        start = c0 + eye_of * w
        total = int(counts.sum())
        rep = np.repeat(np.arange(idx.size), counts)
        first = np.cumsum(counts) - counts
        cols = np.arange(total) - np.repeat(first - start, counts)
        invz = alpha[rep] + beta[rep] * (cols + 0.5)
        return idx[rep], cols, invz

    def _draw_walls(
        self, eyes: np.ndarray, forward: np.ndarray, right: np.ndarray, cy: float
    ) -> None:
        import cv2

        walls = self.scene.walls
        w2 = self.eyes * self.width
        self.wall_depth.fill(np.inf)
        self.wall_top_row.fill(np.inf)
        seg, cols, invz = self._spans(eyes, forward, right)
        if seg.size == 0:
            return
        best = np.zeros(w2)
        np.maximum.at(best, cols, invz)
        winner = np.full(w2, -1, dtype=np.int64)
        win = invz >= best[cols]
        winner[cols[win]] = seg[win]
        c = np.flatnonzero(winner >= 0)
        if c.size == 0:
            return
        k = winner[c]
        eye = (c >= self.width).astype(np.int64)
        px, py = eyes[eye, 0], eyes[eye, 1]
        dx = forward[0] + self.camx2[c] * right[0]
        dy = forward[1] + self.camx2[c] * right[1]
        vertical = walls.axis[k] == 0
        line = walls.line_m[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(vertical, (line - px) / dx, (line - py) / dy)
        t = np.where(np.isfinite(t) & (t > NEAR_M), t, NEAR_M)
        along = np.where(vertical, py + t * dy, px + t * dx)
        u0 = walls.u0[k]
        u = u0 + np.floor((along - walls.a0_m[k]) * TEX_PER_M).astype(np.int64)
        u = np.clip(u, u0, u0 + walls.ulen[k] - 1)
        cam = self.camera
        height = walls.height_m[k]
        level = (t * (TEX_PER_M / cam.fx) > WALL_MIP_FOOTPRINT).astype(np.int64)
        self.wallcols[c] = self.scene.atlas[level, u]
        # shade by depth: a column of the image is a row of wallcols (TEX_ROWS x 3 values)
        shade = np.ones(w2)
        shade[c] = self.shade(t)
        gains = np.asarray(self._gains, dtype=np.float64)
        shade3 = np.clip(shade[:, None] * gains[None, :] * SHADE_ONE + 0.5, 0, 255)
        # tile each column's shade along its texels (a nearest resize is the fastest tiler)
        cv2.resize(
            shade3.astype(np.uint8).reshape(w2, 1, 3),
            (TEX_ROWS, w2),
            dst=self._shade_buf.reshape(w2, TEX_ROWS, 3),
            interpolation=cv2.INTER_NEAREST,
        )
        flat = self.wallcols.reshape(w2, TEX_ROWS * 3)
        cv2.multiply(flat, self._shade_buf, dst=flat, scale=1.0 / SHADE_ONE)
        # texel row at image row r: a + r * b (columns without a wall fall outside: left as is)
        b = np.zeros(w2, dtype=np.float32)
        a = np.full(w2, -1.0e4, dtype=np.float32)
        b[c] = t * TEX_ROWS / (cam.fy * height)
        a[c] = TEX_ROWS * (1.0 - self.scene.camera_height_m / height) + (0.5 - cy) * b[c] - 0.5
        np.multiply(self.rows, b[None, :], out=self.mapx)
        self.mapx += a[None, :]
        cv2.remap(
            self.wallcols,
            self.mapx,
            self.mapy,
            cv2.INTER_NEAREST,
            dst=self.frame,
            borderMode=cv2.BORDER_TRANSPARENT,
        )
        self.wall_depth[c] = t
        self.wall_top_row[c] = cy - (height - self.scene.camera_height_m) * cam.fy / t

    # -- sprites -------------------------------------------------------------------------
    def _sprite_parts(self) -> list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]]:
        """Per texture: BGR colour, opaque mask, mean colour of the opaque texels."""
        parts = []
        for tex in self.scene.sprite_textures:
            color = np.ascontiguousarray(tex[:, :, :3])
            mask = tex[:, :, 3] > 127
            mean = color[mask].mean(axis=0) if mask.any() else np.zeros(3)
            parts.append((color, mask, (int(mean[0]), int(mean[1]), int(mean[2]))))
        return parts

    def _draw_sprites(
        self,
        eyes: np.ndarray,
        forward: np.ndarray,
        right: np.ndarray,
        cy: float,
        moving: Sprites | None,
    ) -> None:
        from drivelog.simulate.scene import Sprites

        sprites = (
            self.scene.sprites if moving is None else Sprites.concat([self.scene.sprites, moving])
        )
        if not len(sprites):
            return
        if self._parts is None:
            self._parts = self._sprite_parts()
        for e in range(self.eyes):
            self._draw_eye_sprites(e, sprites, eye=eyes[e], forward=forward, right=right, cy=cy)

    def _draw_eye_sprites(
        self,
        e: int,
        sprites: Sprites,
        *,
        eye: np.ndarray,
        forward: np.ndarray,
        right: np.ndarray,
        cy: float,
    ) -> None:
        """All sprites of one eye, far to near; decisions vectorised, the loop only draws."""
        import cv2

        assert self._parts is not None
        cam = self.camera
        w, h = self.width, self.height
        lift = self.scene.camera_height_m
        rel = sprites.xy_m - eye
        z = rel @ forward
        ok = (z > 0.15) & (z < MAX_FLOOR_M)
        zs = np.where(ok, z, 1.0)
        sx = cam.cx + cam.fx * (rel @ right) / zs
        half = cam.fx * sprites.size_m[:, 0] / 2 / zs
        ok &= (sx + half > 0) & (sx - half < w) & (2 * half >= SPRITE_MIN_PX)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return
        idx = idx[np.argsort(-z[idx], kind="stable")]
        z = z[idx]
        left, right_px = sx[idx] - half[idx], sx[idx] + half[idx]
        top = cy - (sprites.size_m[idx, 1] - lift) * cam.fy / z
        bottom = cy + lift * cam.fy / z
        c0 = np.clip(np.ceil(left - 0.5), 0, w).astype(np.int64)
        c1 = np.clip(np.ceil(right_px - 0.5), 0, w).astype(np.int64)
        r0 = np.clip(np.ceil(top - 0.5), 0, h).astype(np.int64)
        r1 = np.clip(np.ceil(bottom - 0.5), 0, h).astype(np.int64)
        keep = (c1 > c0) & (r1 > r0)
        if not keep.any():
            return
        depth_row = self.wall_depth[e * w : (e + 1) * w]
        top_row = self.wall_top_row[e * w : (e + 1) * w]
        # nearest wall and highest wall top over each sprite's columns
        counts = np.where(keep, c1 - c0, 1)
        cols = np.repeat(c0, counts) + (
            np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        )
        cols = np.minimum(cols, w - 1)
        starts = np.cumsum(counts) - counts
        nearest_wall = np.minimum.reduceat(depth_row[cols], starts)
        farthest_wall = np.maximum.reduceat(depth_row[cols], starts)
        lowest_top = np.minimum.reduceat(top_row[cols], starts)
        hidden_all = (farthest_wall <= z) & (lowest_top <= r0)
        partly = nearest_wall <= z
        keep &= ~hidden_all
        clipped = (left < 0.5) | (top < 0.5) | (right_px > w - 0.5) | (bottom > h - 0.5)
        factor = self.shade(z)
        view = self.frame[:, e * w : (e + 1) * w]
        rows = zip(
            range(idx.size),
            sprites.texture[idx].tolist(),
            c0.tolist(),
            c1.tolist(),
            r0.tolist(),
            r1.tolist(),
            (partly | clipped).tolist(),
            factor.tolist(),
            strict=True,
        )
        keep_list = keep.tolist()
        for k, texture, a0, a1, b0, b1, slow, f in rows:
            if not keep_list[k]:
                continue
            part = self._parts[texture]
            if not slow:
                if (a1 - a0) * (b1 - b0) <= 12:  # a few pixels: a flat patch
                    mean = part[2]
                    view[b0:b1, a0:a1] = (mean[0] * f, mean[1] * f, mean[2] * f)
                    continue
                col, msk = self._resized(part, a1 - a0, b1 - b0)
                col = self._shade_sprite(col, f)
                cv2.copyTo(col, msk, view[b0:b1, a0:a1])
                continue
            self._blit_clipped(
                view,
                part,
                z=float(z[k]),
                box=(a0, a1, b0, b1),
                frame_box=(float(left[k]), float(right_px[k]), float(top[k]), float(bottom[k])),
                factor=f,
                depth_row=depth_row,
                top_row=top_row,
            )

    def _blit_clipped(
        self,
        view: np.ndarray,
        part: tuple[np.ndarray, np.ndarray, tuple[int, int, int]],
        *,
        z: float,
        box: tuple[int, int, int, int],
        frame_box: tuple[float, float, float, float],
        factor: float,
        depth_row: np.ndarray,
        top_row: np.ndarray,
    ) -> None:
        """A sprite cut by the image border or partly behind a wall: only its visible part of
        the texture is scaled (nearest texel), and wall-hidden columns are masked out."""
        import cv2

        c0, c1, r0, r1 = box
        left, right, top, bottom = frame_box
        color, mask, _mean = part
        th, tw = mask.shape
        sx, sy = tw / (right - left), th / (bottom - top)
        t0 = min(int((c0 + 0.5 - left) * sx), tw - 1)
        t1 = min(max(math.ceil((c1 - 0.5 - left) * sx) + 1, t0 + 1), tw)
        s0 = min(int((r0 + 0.5 - top) * sy), th - 1)
        s1 = min(max(math.ceil((r1 - 0.5 - top) * sy) + 1, s0 + 1), th)
        size = (c1 - c0, r1 - r0)
        col = cv2.resize(color[s0:s1, t0:t1], size, interpolation=cv2.INTER_NEAREST)
        msk = cv2.resize(mask[s0:s1, t0:t1].view(np.uint8), size, interpolation=cv2.INTER_NEAREST)
        hidden = depth_row[c0:c1] <= z
        if hidden.any():
            above = np.arange(r0, r1)[:, None] < top_row[c0:c1][None, :]
            msk[~(above | ~hidden[None, :])] = 0
        col = self._shade_sprite(col, factor)
        cv2.copyTo(col, msk, view[r0:r1, c0:c1])

    def _shade_sprite(self, color: np.ndarray, factor: float) -> np.ndarray:
        """A sprite's texels under its distance shading and the camera's gains."""
        import cv2

        b, g, r = self._gains
        if factor >= SPRITE_SHADE_MIN and b == g == r == 1.0:
            return color
        matrix = np.diag([b * factor, g * factor, r * factor]).astype(np.float32)
        return cv2.transform(color, matrix)

    def _resized(
        self, part: tuple[np.ndarray, np.ndarray, tuple[int, int, int]], width: int, height: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """A sprite scaled to ``width x height`` (nearest texel), cached: sizes repeat."""
        import cv2

        key = (id(part[0]), width, height)
        hit = self._resize_cache.get(key)
        if hit is None:
            if len(self._resize_cache) > RESIZE_CACHE_SIZE:
                self._resize_cache.clear()
            color, mask, _mean = part
            hit = (
                cv2.resize(color, (width, height), interpolation=cv2.INTER_NEAREST),
                cv2.resize(mask.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST),
            )
            self._resize_cache[key] = hit
        return hit
