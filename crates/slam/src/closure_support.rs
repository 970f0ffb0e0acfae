//! Confirmation of weak loop closures by independent, agreeing closures nearby in time.
//!
//! A registration below the strong thresholds is only accepted when other closures found
//! within `consistency_window` query keyframes agree with it through the odometry between
//! them (the cycle `T_m1_q1 * T_q1_q2 = T_m1_m2 * T_m2_q2`), and (by default) at least one of
//! them is a strong closure: weak registrations alone never open a new link between two parts
//! of the map, they only add to a link a strong registration made.
//!
//! Support is counted in *distinct earlier keyframes*, never the weak closure's own match:
//! two registrations against the same earlier scan share that scan's ambiguity (a symmetric
//! intersection fools both the same way), so they are one piece of evidence, not two.
//!
//! Why (simulated 9 km traversal along Oxford full_seq_1, session 2): weak closures that
//! confirmed each other were the only false closures accepted, in two forms: queries 1516,
//! 1518 and 1520 all matched to keyframe 22 (72 m / 92 degrees off), and, with support
//! counted per distinct keyframe, an aliased street: queries 1574-1586 against the
//! consecutive old keyframes 52-56, all consistently 225 m / 80 degrees off. No strong
//! registration was false (none of about 450 over three runs).

use std::collections::{BTreeSet, VecDeque};

use radar_io::Pose2;

use crate::loop_detection::LoopClosureConfig;
use crate::types::{LoopClosure, Rejection};

/// Closures of the recent query keyframes, for confirming weak ones.
#[derive(Debug, Default)]
pub(crate) struct SupportWindow {
    /// Weak closures in the window, with whether they were accepted already.
    weak: VecDeque<(LoopClosure, bool)>,
    /// Strong closures accepted in the window.
    strong: VecDeque<LoopClosure>,
}

impl SupportWindow {
    /// Remembers closures accepted on their own (strong ones) as support for weak ones.
    pub(crate) fn add_strong(&mut self, closures: &[LoopClosure]) {
        self.strong.extend(closures.iter().cloned());
    }

    /// Offers a weak closure. Returns the closures this confirms: the weak closure itself
    /// (unless `accepted_query` says its query keyframe has a closure already) and the
    /// earlier weak ones in the window that agree with it and were not accepted yet.
    /// `odometry[k]` is keyframe k's dead-reckoned pose.
    pub(crate) fn offer_weak(
        &mut self,
        config: &LoopClosureConfig,
        odometry: &[Pose2],
        closure: LoopClosure,
        accepted_query: bool,
    ) -> Vec<LoopClosure> {
        let agreeing_weak: Vec<usize> = self
            .weak
            .iter()
            .enumerate()
            .filter(|(_, (other, _))| independent_agreement(config, odometry, other, &closure))
            .map(|(i, _)| i)
            .collect();
        let agreeing_strong: Vec<&LoopClosure> = self
            .strong
            .iter()
            .filter(|s| independent_agreement(config, odometry, s, &closure))
            .collect();
        let anchored = !config.weak_needs_strong_anchor || !agreeing_strong.is_empty();
        let matches = agreeing_weak
            .iter()
            .map(|&i| &self.weak[i].0)
            .chain(agreeing_strong)
            .map(|c| c.match_keyframe);
        let support = if config.weak_support_distinct_matches {
            matches.collect::<BTreeSet<usize>>().len()
        } else {
            matches.count()
        };
        let confirmed = anchored && support >= config.weak_min_support;
        let mut out = Vec::new();
        if confirmed {
            for i in agreeing_weak {
                let (other, used) = &mut self.weak[i];
                if !*used {
                    *used = true;
                    out.push(other.clone());
                }
            }
            if !accepted_query
                && !out
                    .iter()
                    .any(|c| c.query_keyframe == closure.query_keyframe)
            {
                out.push(closure.clone());
            }
        }
        self.weak.push_back((closure, confirmed));
        out
    }

    /// Drops closures whose query keyframe left the window at `keyframe`; returns the weak
    /// ones that were never confirmed (rejected).
    pub(crate) fn expire(
        &mut self,
        config: &LoopClosureConfig,
        keyframe: usize,
    ) -> Vec<(LoopClosure, Rejection)> {
        let old = |c: &LoopClosure| c.query_keyframe + config.consistency_window < keyframe;
        while self.strong.front().is_some_and(old) {
            self.strong.pop_front();
        }
        let mut rejected = Vec::new();
        while self.weak.front().is_some_and(|(c, _)| old(c)) {
            if let Some((c, used)) = self.weak.pop_front() {
                if !used {
                    rejected.push((c, Rejection::Geometry));
                }
            }
        }
        rejected
    }
}

/// Whether `other` is evidence for `closure` that agrees with it: another query keyframe and,
/// when `config.weak_support_distinct_matches`, another matched keyframe.
fn independent_agreement(
    config: &LoopClosureConfig,
    odometry: &[Pose2],
    other: &LoopClosure,
    closure: &LoopClosure,
) -> bool {
    if config.weak_support_distinct_matches && other.match_keyframe == closure.match_keyframe {
        return false;
    }
    consistent(config, odometry, other, closure)
}

/// Whether two closures agree through the odometry between their keyframes:
/// `T_m1_q1 * T_q1_q2 = T_m1_m2 * T_m2_q2` within `consistency_max_error_m` and 2 degrees.
pub(crate) fn consistent(
    config: &LoopClosureConfig,
    odometry: &[Pose2],
    a: &LoopClosure,
    b: &LoopClosure,
) -> bool {
    let get = |k: usize| odometry.get(k).copied();
    let (Some(q1), Some(q2), Some(m1), Some(m2)) = (
        get(a.query_keyframe),
        get(b.query_keyframe),
        get(a.match_keyframe),
        get(b.match_keyframe),
    ) else {
        return false;
    };
    if a.query_keyframe == b.query_keyframe {
        return false;
    }
    let lhs = a.pose * (q1.inverse() * q2);
    let rhs = (m1.inverse() * m2) * b.pose;
    let e = lhs.inverse() * rhs;
    e.translation.vector.norm() <= config.consistency_max_error_m
        && e.rotation.angle().abs() <= 2f64.to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use radar_io::pose_from_xyyaw;

    /// Keyframes 2 m apart along a straight street (x forward), 200 keyframes.
    fn street() -> Vec<Pose2> {
        (0..200)
            .map(|k| pose_from_xyyaw(2.0 * k as f64, 0.0, 0.0))
            .collect()
    }

    fn closure(
        odometry: &[Pose2],
        query: usize,
        matched: usize,
        truth_error: Pose2,
    ) -> LoopClosure {
        LoopClosure {
            query_keyframe: query,
            match_keyframe: matched,
            query_frame: query * 8,
            match_frame: matched * 8,
            query_radar_timestamp: query as i64 * 2_000_000,
            match_radar_timestamp: matched as i64 * 2_000_000,
            pose: odometry[matched].inverse() * odometry[query] * truth_error,
            covariance: Matrix3::identity() * 0.01,
            similarity: 0.92,
            inlier_weight: 0.62,
            residual_m: 0.31,
            odometry_prediction: odometry[matched].inverse() * odometry[query],
            path_between_m: 2.0 * (query - matched) as f64,
        }
    }

    /// Offers weak closures in query order, expiring the window as keyframes pass; returns
    /// the accepted ones.
    fn accepted(
        config: &LoopClosureConfig,
        odometry: &[Pose2],
        offers: Vec<LoopClosure>,
    ) -> Vec<LoopClosure> {
        anchored_by(config, odometry, &[], offers)
    }

    /// As [`accepted`] with strong closures in the window first.
    fn anchored_by(
        config: &LoopClosureConfig,
        odometry: &[Pose2],
        strong: &[LoopClosure],
        offers: Vec<LoopClosure>,
    ) -> Vec<LoopClosure> {
        let mut window = SupportWindow::default();
        window.add_strong(strong);
        let mut out: Vec<LoopClosure> = Vec::new();
        for c in offers {
            window.expire(config, c.query_keyframe);
            let taken = out.iter().any(|a| a.query_keyframe == c.query_keyframe);
            out.extend(window.offer_weak(config, odometry, c, taken));
        }
        out
    }

    /// A planted false cluster: three queries 8 keyframes apart, each registered against the
    /// same earlier keyframe 10 with the same wrong 90-degree answer (a symmetric intersection
    /// seen in a revisit across the street): they agree with each other through odometry.
    fn planted_false_cluster(odometry: &[Pose2]) -> Vec<LoopClosure> {
        // In the match's frame the queries sit where they would if the query street crossed
        // the old one at keyframe 10 at 90 degrees: self-consistent, and wrong.
        let crossing = odometry[10] * pose_from_xyyaw(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        [150, 151, 152]
            .into_iter()
            .map(|q| {
                let mut c = closure(odometry, q, 10, Pose2::identity());
                let along = odometry[150].inverse() * odometry[q];
                c.pose = odometry[10].inverse() * crossing * along;
                c
            })
            .collect()
    }

    #[test]
    fn registrations_against_one_old_scan_do_not_confirm_each_other() {
        let odometry = street();
        let config = LoopClosureConfig::default();
        let planted = planted_false_cluster(&odometry);
        // They do agree through odometry: the old rule (any two agreeing weak closures)
        // accepted them.
        assert!(consistent(&config, &odometry, &planted[0], &planted[2]));
        let old_rule = LoopClosureConfig {
            weak_support_distinct_matches: false,
            weak_needs_strong_anchor: false,
            weak_min_support: 2,
            ..config.clone()
        };
        assert_eq!(accepted(&old_rule, &odometry, planted.clone()).len(), 3);
        // Counted as evidence from distinct earlier keyframes, they are one piece: rejected.
        assert!(accepted(&config, &odometry, planted).is_empty());
    }

    #[test]
    fn true_weak_closures_next_to_a_strong_one_are_accepted() {
        let odometry = street();
        // Revisit of keyframes 20.. by keyframes 120..: small registration errors.
        let offers: Vec<LoopClosure> = (0..4)
            .map(|i| {
                let e = pose_from_xyyaw(0.1 * i as f64, -0.05, 0.002);
                closure(&odometry, 120 + 2 * i, 20 + 2 * i, e)
            })
            .collect();
        let strong = closure(&odometry, 118, 18, Pose2::identity());
        let config = LoopClosureConfig::default();
        let got = anchored_by(&config, &odometry, &[strong], offers.clone());
        let queries: Vec<usize> = got.iter().map(|c| c.query_keyframe).collect();
        assert_eq!(queries, vec![120, 122, 124, 126]);
        // Without the strong closure they are not enough on their own...
        assert!(accepted(&config, &odometry, offers.clone()).is_empty());
        // ... unless the anchor is switched off: then the third confirms itself and the
        // first two, and the fourth is confirmed by them.
        let unanchored = LoopClosureConfig {
            weak_needs_strong_anchor: false,
            weak_min_support: 2,
            ..Default::default()
        };
        let got = accepted(&unanchored, &odometry, offers);
        let queries: Vec<usize> = got.iter().map(|c| c.query_keyframe).collect();
        assert_eq!(queries, vec![120, 122, 124, 126]);
    }

    #[test]
    fn a_strong_closure_anchors_a_weak_one_but_not_a_contradicting_one() {
        let odometry = street();
        let config = LoopClosureConfig::default();
        let mut window = SupportWindow::default();
        window.add_strong(&[closure(&odometry, 120, 20, Pose2::identity())]);
        let wrong = closure(&odometry, 122, 24, pose_from_xyyaw(3.0, 0.0, 0.0));
        assert!(window
            .offer_weak(&config, &odometry, wrong, false)
            .is_empty());
        let right = closure(&odometry, 124, 26, pose_from_xyyaw(0.2, 0.1, 0.0));
        assert_eq!(window.offer_weak(&config, &odometry, right, false).len(), 1);
    }

    #[test]
    fn an_aliased_street_of_weak_closures_needs_a_strong_anchor() {
        let odometry = street();
        // A new street (queries 150..) that looks like the old one at keyframes 40.. seen
        // rotated by 80 degrees: every query matches another old keyframe, all consistently.
        let alias = pose_from_xyyaw(0.0, 0.0, 80f64.to_radians());
        let offers: Vec<LoopClosure> = (0..4)
            .map(|i| {
                let (q, m) = (150 + 2 * i, 40 + 2 * i);
                let mut c = closure(&odometry, q, m, Pose2::identity());
                let along = odometry[150].inverse() * odometry[q];
                c.pose = odometry[m].inverse() * odometry[40] * alias * along;
                c
            })
            .collect();
        assert!(consistent(
            &LoopClosureConfig::default(),
            &odometry,
            &offers[0],
            &offers[3]
        ));
        // Counting distinct matches alone accepts it...
        let unanchored = LoopClosureConfig {
            weak_needs_strong_anchor: false,
            weak_min_support: 2,
            ..Default::default()
        };
        assert_eq!(accepted(&unanchored, &odometry, offers.clone()).len(), 4);
        // ... the anchor rule does not.
        let config = LoopClosureConfig::default();
        assert!(accepted(&config, &odometry, offers).is_empty());
    }

    #[test]
    fn unconfirmed_weak_closures_are_rejected_when_they_leave_the_window() {
        let odometry = street();
        let config = LoopClosureConfig::default();
        let mut window = SupportWindow::default();
        let lone = closure(&odometry, 100, 10, Pose2::identity());
        assert!(window
            .offer_weak(&config, &odometry, lone, false)
            .is_empty());
        assert!(window
            .expire(&config, 100 + config.consistency_window)
            .is_empty());
        let gone = window.expire(&config, 101 + config.consistency_window);
        assert_eq!(gone.len(), 1);
        assert_eq!(gone[0].1, Rejection::Geometry);
    }
}
