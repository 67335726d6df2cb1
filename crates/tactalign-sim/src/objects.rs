//! The objects of each task in the paper's three categories, with the sizes and
//! masses of paper Table 2 (dimensions the table does not give are typical values
//! for the object, stated here).

use serde::Serialize;
use tactalign_data::recording::ObjectCategory;
use tactalign_data::task::Task;

/// One object: a box for pivoting, an adapter for insertion, a lid and bottle for
/// lid closing, a bulb for light-bulb screwing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObjectSpec {
    /// Name as in the paper.
    pub name: &'static str,
    /// The task it belongs to.
    pub task: Task,
    /// Which demonstrations it appears in.
    pub category: ObjectCategory,
    /// Size, metres: length (x), width (y), height (z). Pivoting: the box's length is
    /// the paper's Length, lying flat. Insertion: height is the paper's Height.
    /// Lid closing: height and width are the bottle's (the paper's figures).
    pub size_m: [f32; 3],
    /// Mass, kilograms (paper Table 2 where given).
    pub mass_kg: f32,
    /// Friction coefficient of its surface.
    pub friction: f32,
}

const fn obj(
    name: &'static str,
    task: Task,
    category: ObjectCategory,
    size_m: [f32; 3],
    mass_kg: f32,
    friction: f32,
) -> ObjectSpec {
    ObjectSpec { name, task, category, size_m, mass_kg, friction }
}

use ObjectCategory::{HumanOnly, SeenByBoth, UnseenByBoth};
use Task::{Insertion, LidClosing, LightBulb, Pivoting};

/// Every object. Pivoting boxes: paper Length and Weight; widths and thicknesses
/// typical for the item. Insertion adapters: paper Height and Weight; plug bodies
/// 40 x 40 mm (50 mm for the heavy ones). Lid closing: paper bottle Height and Width,
/// lid masses 40 to 120 g. Light bulb: an A19 bulb, 60 mm, 30 g.
pub const OBJECTS: &[ObjectSpec] = &[
    obj("cheezit", Pivoting, SeenByBoth, [0.210, 0.150, 0.060], 0.558, 0.5),
    obj("z", Pivoting, HumanOnly, [0.140, 0.100, 0.050], 0.117, 0.5),
    obj("tissue", Pivoting, HumanOnly, [0.130, 0.110, 0.090], 0.191, 0.5),
    obj("realsense", Pivoting, HumanOnly, [0.146, 0.090, 0.060], 0.143, 0.5),
    obj("tape", Pivoting, UnseenByBoth, [0.100, 0.100, 0.050], 0.146, 0.6),
    obj("spray", Pivoting, UnseenByBoth, [0.200, 0.060, 0.060], 0.366, 0.4),
    obj("can_box", Pivoting, UnseenByBoth, [0.120, 0.080, 0.050], 0.045, 0.5),
    obj("rvp_plus", Insertion, SeenByBoth, [0.040, 0.040, 0.066], 0.083, 0.6),
    obj("mac", Insertion, HumanOnly, [0.050, 0.050, 0.080], 0.165, 0.6),
    obj("cana", Insertion, HumanOnly, [0.040, 0.040, 0.050], 0.090, 0.6),
    obj("belkin", Insertion, UnseenByBoth, [0.040, 0.040, 0.066], 0.080, 0.6),
    obj("tkdy", Insertion, UnseenByBoth, [0.040, 0.040, 0.050], 0.088, 0.6),
    obj("fnrsi", Insertion, UnseenByBoth, [0.050, 0.050, 0.070], 0.176, 0.6),
    obj("haweek", LidClosing, SeenByBoth, [0.100, 0.100, 0.095], 0.060, 0.7),
    obj("thermos", LidClosing, HumanOnly, [0.085, 0.085, 0.100], 0.080, 0.7),
    obj("cyxw", LidClosing, HumanOnly, [0.095, 0.095, 0.140], 0.070, 0.7),
    obj("energify", LidClosing, UnseenByBoth, [0.093, 0.093, 0.130], 0.090, 0.7),
    obj("haers", LidClosing, UnseenByBoth, [0.100, 0.100, 0.110], 0.120, 0.7),
    obj("bulb", LightBulb, SeenByBoth, [0.060, 0.060, 0.060], 0.030, 0.8),
];

/// The objects of `task`, seen-by-both first.
pub fn objects_of(task: Task) -> impl Iterator<Item = &'static ObjectSpec> {
    OBJECTS.iter().filter(move |o| o.task == task)
}

/// The object named `name`.
pub fn object(name: &str) -> Option<&'static ObjectSpec> {
    OBJECTS.iter().find(|o| o.name == name)
}

/// The seen-by-both object of `task`.
pub fn seen_object(task: Task) -> Option<&'static ObjectSpec> {
    objects_of(task).find(|o| o.category == SeenByBoth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_has_one_seen_object_and_the_papers_counts() {
        for (task, human_only, unseen) in [(Pivoting, 3, 3), (Insertion, 2, 3), (LidClosing, 2, 2)] {
            let objects: Vec<_> = objects_of(task).collect();
            assert_eq!(objects.iter().filter(|o| o.category == SeenByBoth).count(), 1);
            assert_eq!(objects.iter().filter(|o| o.category == HumanOnly).count(), human_only);
            assert_eq!(objects.iter().filter(|o| o.category == UnseenByBoth).count(), unseen);
        }
        assert_eq!(object("cheezit").map(|o| o.mass_kg), Some(0.558));
    }
}
