//! A muscle's path at a posture as OpenSim's `GeometryPath::computePath` finds it: the active
//! path points, then each PathWrap applied in turn, its tangent points placed by the wrap
//! algorithms; and the path's length.
//!
//! Tangent points are placed as OpenSim places them, including its caching of their ground
//! locations per posture (see [`OsimModel::compute_path`]), which makes the path of a muscle
//! over several wrap objects depend on the pass in which each tangent point was first placed.

use nalgebra::Vector3;

mod segments;

#[cfg(test)]
pub(super) use segments::tests as segment_tests;

use super::wrap::{self, CylinderTangents, WrapOutcome, WrapStatus};
use super::Pose;
use crate::models::opensim::model::{
    GeometryPath, OsimModel, PathPoint, PathWrap, PointKind, Shape, WrapObject,
};
use segments::{least_change, Candidate, Pending, SolvedSegments};

/// A node of a path at a posture: a path point, or one of a PathWrap's two tangent points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Node {
    Point(usize),
    Tangent { wrap: usize, second: bool },
}

/// A PathWrap's tangent points (wrap object's body frame) and its surface length.
type Tangents = (Vector3<f64>, Vector3<f64>, f64);

/// A path found at a posture.
#[derive(Debug, Clone)]
pub(super) struct PathState {
    pub(super) nodes: Vec<Node>,
    /// Every path point's location in ground at the posture (active or not).
    points: Vec<Vector3<f64>>,
    /// Per PathWrap: tangent points in the wrap object's body frame and the surface length.
    pub(super) tangents: Vec<Option<Tangents>>,
    /// Per PathWrap: the ground locations of its two tangent points as first asked for at this
    /// posture (see [`OsimModel::compute_path`]).
    pub(super) frozen: Vec<[Option<Vector3<f64>>; 2]>,
}

impl PathState {
    /// Takes PathWrap `w`'s tangent points out of the path.
    fn remove_wrap(&mut self, w: usize) {
        self.nodes
            .retain(|n| !matches!(n, Node::Tangent { wrap, .. } if *wrap == w));
        self.tangents[w] = None;
    }
}

impl OsimModel {
    pub(super) fn point_location(point: &PathPoint, coordinates: &[f64]) -> Vector3<f64> {
        let local = match &point.kind {
            PointKind::Moving { location } => Vector3::new(
                location[0]
                    .0
                    .value(location[0].1.map_or(0.0, |c| coordinates[c])),
                location[1]
                    .0
                    .value(location[1].1.map_or(0.0, |c| coordinates[c])),
                location[2]
                    .0
                    .value(location[2].1.map_or(0.0, |c| coordinates[c])),
            ),
            _ => point.location,
        };
        point.frame.offset.apply(&local)
    }

    pub(super) fn point_active(point: &PathPoint, coordinates: &[f64]) -> bool {
        match &point.kind {
            PointKind::Conditional { coordinate, range } => {
                let v = coordinates[*coordinate];
                v >= range.0 && v <= range.1
            }
            _ => true,
        }
    }

    pub(super) fn node_body(&self, path: &GeometryPath, node: Node) -> usize {
        match node {
            Node::Point(i) => path.points[i].frame.body,
            Node::Tangent { wrap, .. } => self.wrap_objects[path.wraps[wrap].wrap_object].body,
        }
    }

    pub(super) fn node_ground(
        &self,
        path: &GeometryPath,
        state: &PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        match node {
            Node::Point(i) => {
                let p = &path.points[i];
                pose.bodies[p.frame.body].apply(&Self::point_location(p, &pose.coordinates))
            }
            Node::Tangent { wrap, second } => {
                let (r1, r2, _) = state.tangents[wrap].expect("tangent node of a wrapped PathWrap");
                let body = self.wrap_objects[path.wraps[wrap].wrap_object].body;
                pose.bodies[body].apply(if second { &r2 } else { &r1 })
            }
        }
    }

    /// A node's location in ground as OpenSim reports it (`Point::getLocationInGround`): a
    /// tangent point's location as first asked for at this posture, if it has been. `pose` is
    /// the one `state` was found at (a path point's location is the one found then).
    pub(super) fn node_reported(
        &self,
        path: &GeometryPath,
        state: &PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        if let Node::Tangent { wrap, second } = node {
            if let Some(g) = state.frozen[wrap][usize::from(second)] {
                return g;
            }
        }
        self.node_at_posture(path, state, node, pose)
    }

    /// [`Self::node_ground`] at the posture `state` was found at, which `pose` must be: a path
    /// point's location as found then.
    pub(super) fn node_at_posture(
        &self,
        path: &GeometryPath,
        state: &PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        match node {
            Node::Point(i) => state.points[i],
            Node::Tangent { .. } => self.node_ground(path, state, node, pose),
        }
    }

    /// [`Self::node_reported`], freezing a tangent point's location on the first request.
    fn node_reported_freezing(
        &self,
        path: &GeometryPath,
        state: &mut PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        let g = self.node_reported(path, state, node, pose);
        if let Node::Tangent { wrap, second } = node {
            state.frozen[wrap][usize::from(second)] = Some(g);
        }
        g
    }

    /// OpenSim's `GeometryPath::computePath`: the active points, then the wrap objects applied
    /// in turn (up to 8 passes when there are several, until the length settles).
    ///
    /// OpenSim caches a point's ground location per posture (`Point::getLocationInGround`
    /// fills a Position-stage cache entry on first use), and a PathWrap's two tangent points
    /// are the same point objects on every pass. So the first time a tangent point's ground
    /// location is asked for (the path length after the pass that placed it, or a length
    /// change of a "wrapped" segment ending on it), that location stays for the rest of the
    /// posture, while later passes move the point in its body (`setLocation`). The wrap
    /// algorithms read the moved location (`getLocation`, converted to the wrap frame); the
    /// path length, the segment length changes, the reported path and the segment directions
    /// of the moment arm read the first one. Passes converge on the latter's length. Where a
    /// later pass moves a tangent point far (arm26's TRIlong over TRIlonghh and TRIlongglen at
    /// high shoulder elevation), OpenSim's path is then not the converged one; it is reproduced
    /// here as OpenSim computes it.
    pub(super) fn compute_path(&self, path: &GeometryPath, pose: &Pose) -> PathState {
        let mut state = PathState {
            nodes: {
                // Room for every wrap's tangent points, which the passes insert.
                let mut nodes = Vec::with_capacity(path.points.len() + 2 * path.wraps.len());
                nodes.extend(
                    (0..path.points.len())
                        .filter(|&i| Self::point_active(&path.points[i], &pose.coordinates))
                        .map(Node::Point),
                );
                nodes
            },
            points: path
                .points
                .iter()
                .map(|p| {
                    pose.bodies[p.frame.body].apply(&Self::point_location(p, &pose.coordinates))
                })
                .collect(),
            tangents: vec![None; path.wraps.len()],
            frozen: vec![[None, None]; path.wraps.len()],
        };
        if path.wraps.is_empty() {
            return state;
        }
        let single = path.wraps.len() == 1;
        let mut order: Vec<usize> = (0..path.wraps.len()).collect();
        let mut results = vec![WrapStatus::NoWrap; path.wraps.len()];
        let passes = if single { 1 } else { 8 };
        let mut last_length = f64::INFINITY;
        let mut solved = SolvedSegments::with_capacity(4 * path.wraps.len());
        for pass in 0..passes {
            for slot in 0..order.len() {
                results[slot] = WrapStatus::NoWrap;
                match self.apply_wrap(path, pose, &mut state, order[slot], single, &mut solved) {
                    Some(status) => results[slot] = status,
                    None => break,
                }
            }
            for k in 0..state.nodes.len() {
                let node = state.nodes[k];
                self.node_reported_freezing(path, &mut state, node, pose);
            }
            let length = self.path_length(path, &state, pose);
            if (length - last_length).abs() < 0.0005 {
                break;
            }
            last_length = length;
            if pass == 0
                && !single
                && results[0] == WrapStatus::NoWrap
                && results[1] == WrapStatus::InsideRadius
            {
                order.swap(0, 1);
                state.remove_wrap(0);
            }
        }
        state
    }

    /// Applies PathWrap `w` to the path as it stands: its tangent points removed, then, if its
    /// wrap object is active, placed on the segment of its range that must wrap, or else on the
    /// wrapped segment whose length grows least. Returns the status of the last segment tried
    /// (no wrap when none was), or `None` when the path holds no active point of the range,
    /// which ends the pass.
    ///
    /// Every segment's status is decided first ([`Self::prepare_segment`]); only the wrapped
    /// segments that can still grow least get their surface paths ([`least_change`]),
    /// so the choice, the tangent points and the statuses are those of solving every segment.
    fn apply_wrap(
        &self,
        path: &GeometryPath,
        pose: &Pose,
        state: &mut PathState,
        w: usize,
        single: bool,
        solved: &mut SolvedSegments,
    ) -> Option<WrapStatus> {
        state.remove_wrap(w);
        let pw = &path.wraps[w];
        let object = &self.wrap_objects[pw.wrap_object];
        if !object.active {
            return Some(WrapStatus::NoWrap);
        }
        let (start, end) = Self::wrap_range(path, pose, state, pw)?;
        let mut status = WrapStatus::NoWrap;
        let mut best: Option<(usize, WrapOutcome)> = None;
        let mut wrapped = Vec::with_capacity(end - start);
        for segment in start..end {
            let (a, b) = (state.nodes[segment], state.nodes[segment + 1]);
            if let (Node::Tangent { wrap: wa, .. }, Node::Tangent { wrap: wb, .. }) = (a, b) {
                if path.wraps[wa].wrap_object == path.wraps[wb].wrap_object {
                    continue;
                }
            }
            let ga = self.node_at_posture(path, state, a, pose);
            let gb = self.node_at_posture(path, state, b, pose);
            let pending = solved.get_or_decide(w, &ga, &gb, || {
                self.prepare_segment(object, pw, &ga, &gb, pose, single)
            });
            status = pending.status();
            match status {
                WrapStatus::Mandatory => {
                    best = Some((segment, solved.finish(w, &ga, &gb, pending, object)));
                    break;
                }
                WrapStatus::Wrapped => {
                    let ra = self.node_reported_freezing(path, state, a, pose);
                    let rb = self.node_reported_freezing(path, state, b, pose);
                    let body = &pose.bodies[object.body];
                    wrapped.push(Candidate {
                        segment,
                        ends: (ga, gb),
                        reported: (ra, rb),
                        bound: pending.added_length_bound(object, body, (ra, rb)),
                        pending,
                    });
                }
                _ => {}
            }
        }
        if best.is_none() {
            best = least_change(object, &pose.bodies[object.body], wrapped, w, solved);
        }
        if let Some((segment, outcome)) = best {
            if outcome.has_surface_points {
                state.tangents[w] = Some((outcome.r1, outcome.r2, outcome.surface_length));
                state.nodes.insert(
                    segment + 1,
                    Node::Tangent {
                        wrap: w,
                        second: false,
                    },
                );
                state.nodes.insert(
                    segment + 2,
                    Node::Tangent {
                        wrap: w,
                        second: true,
                    },
                );
            }
        }
        Some(status)
    }

    /// The positions in the path's nodes of the first and last active path points of the
    /// PathWrap's range, if the path holds any.
    fn wrap_range(
        path: &GeometryPath,
        pose: &Pose,
        state: &PathState,
        pw: &PathWrap,
    ) -> Option<(usize, usize)> {
        let n_points = path.points.len() as i64;
        let first = if pw.range.0 < 1 { 0 } else { pw.range.0 - 1 };
        let last = if pw.range.1 < 1 {
            n_points - 1
        } else {
            pw.range.1 - 1
        };
        let active = |i: i64| Self::point_active(&path.points[i as usize], &pose.coordinates);
        let start_point = (first..=last).find(|&i| active(i))?;
        let end_point = (first..=last).rev().find(|&i| active(i))?;
        let find = |p: i64| {
            state
                .nodes
                .iter()
                .position(|n| *n == Node::Point(p as usize))
        };
        Some((find(start_point)?, find(end_point)?))
    }

    /// PathWrap `pw`'s wrap of the segment a..b (ground) decided up to its surface path.
    fn prepare_segment(
        &self,
        object: &WrapObject,
        pw: &PathWrap,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        pose: &Pose,
        single_wrap: bool,
    ) -> Pending {
        let in_body = |p: &Vector3<f64>| pose.bodies[object.body].apply_inverse(p);
        let p1 = object.pose.apply_inverse(&in_body(a));
        let p2 = object.pose.apply_inverse(&in_body(b));
        let in_object = match &object.shape {
            Shape::Cylinder { radius, length } => {
                let tangents = if single_wrap {
                    CylinderTangents::Preliminary
                } else {
                    CylinderTangents::Refined
                };
                match wrap::prepare_cylinder(&p1, &p2, *radius, *length, object.quadrant, tangents)
                {
                    Ok(cylinder) => return Pending::Cylinder(cylinder),
                    Err(outcome) => outcome,
                }
            }
            Shape::Ellipsoid { dimensions } => {
                wrap::wrap_ellipsoid(&p1, &p2, dimensions, object.quadrant, pw.method)
            }
            Shape::Sphere { radius } => wrap::wrap_sphere(&p1, &p2, *radius, object.quadrant),
            Shape::Torus {
                inner_radius,
                outer_radius,
            } => match wrap::prepare_torus(&p1, &p2, *inner_radius, *outer_radius, object.quadrant)
            {
                Some(torus) => return Pending::Torus(torus),
                None => WrapOutcome::none(WrapStatus::NoWrap),
            },
        };
        Pending::Done(Pending::in_body(object, in_object))
    }

    pub(super) fn path_length(&self, path: &GeometryPath, state: &PathState, pose: &Pose) -> f64 {
        let mut length = [0.0];
        self.add_segment_lengths(path, state, pose, |_| 0, &mut length);
        length[0]
    }

    /// Adds each segment's length (a wrap's surface length for the pair of its tangent points)
    /// to `lengths[piece(segment)]`, segments numbered along the path from 0.
    pub(super) fn add_segment_lengths(
        &self,
        path: &GeometryPath,
        state: &PathState,
        pose: &Pose,
        piece: impl Fn(usize) -> usize,
        lengths: &mut [f64],
    ) {
        for (s, pair) in state.nodes.windows(2).enumerate() {
            let length = &mut lengths[piece(s)];
            if let (
                Node::Tangent { wrap: wa, .. },
                Node::Tangent {
                    wrap: wb,
                    second: true,
                },
            ) = (pair[0], pair[1])
            {
                if path.wraps[wa].wrap_object == path.wraps[wb].wrap_object {
                    *length += state.tangents[wb].map_or(0.0, |t| t.2);
                    continue;
                }
            }
            *length += (self.node_reported(path, state, pair[1], pose)
                - self.node_reported(path, state, pair[0], pose))
            .norm();
        }
    }
}

impl GeometryPath {
    /// Whether point `i` is where [`OsimModel::piece_lengths_and_moment_arms`] cuts the path:
    /// an interior point that is always on it (a fixed or moving one).
    fn is_cut(&self, i: usize) -> bool {
        i > 0
            && i + 1 < self.points.len()
            && !matches!(self.points[i].kind, PointKind::Conditional { .. })
    }

    /// The number of pieces the cuts make.
    pub(super) fn pieces(&self) -> usize {
        (0..self.points.len()).filter(|&i| self.is_cut(i)).count() + 1
    }

    /// The piece of each segment (pair of consecutive nodes) of the path found in `state`:
    /// the number of cuts at or before the last path point at or before the segment's start
    /// (so that a path whose first points are inactive numbers its pieces as a whole one
    /// does).
    pub(super) fn segment_pieces(&self, state: &PathState) -> Vec<usize> {
        let (mut piece, mut counted) = (0, 0);
        state
            .nodes
            .windows(2)
            .map(|pair| {
                if let Node::Point(i) = pair[0] {
                    piece += (counted..=i).filter(|&c| self.is_cut(c)).count();
                    counted = i + 1;
                }
                piece
            })
            .collect()
    }
}
