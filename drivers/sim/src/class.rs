//! The project's class convention and the kinds of object a scene holds.

use serde::{Deserialize, Serialize};

/// Number of object classes the detector knows.
pub const NUM_CLASSES: usize = 6;
/// Length of a detection's score vector: the six classes, then background.
pub const NUM_SCORES: usize = 7;
/// Index of background in a score vector.
pub const BACKGROUND_INDEX: usize = 6;

/// One of the paper's six object classes; the discriminant is the class id used project-wide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectClass {
    /// Class id 0.
    Couch = 0,
    /// Class id 1.
    PottedPlant = 1,
    /// Class id 2.
    Bed = 2,
    /// Class id 3.
    DiningTable = 3,
    /// Class id 4.
    Toilet = 4,
    /// Class id 5.
    Tv = 5,
}

impl ObjectClass {
    /// All classes in id order.
    pub const ALL: [Self; NUM_CLASSES] = [
        Self::Couch,
        Self::PottedPlant,
        Self::Bed,
        Self::DiningTable,
        Self::Toilet,
        Self::Tv,
    ];

    /// The project-wide class id (0..=5).
    #[must_use]
    pub fn id(self) -> usize {
        self as usize
    }

    /// The class with id `id`, if any.
    #[must_use]
    pub fn from_id(id: usize) -> Option<Self> {
        Self::ALL.get(id).copied()
    }

    /// The snake_case name used in files and labels.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Couch => "couch",
            Self::PottedPlant => "potted_plant",
            Self::Bed => "bed",
            Self::DiningTable => "dining_table",
            Self::Toilet => "toilet",
            Self::Tv => "tv",
        }
    }
}

/// Furniture that is none of the six classes; the detector sometimes mistakes it for one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistractorKind {
    /// Four legs, a seat and a back.
    Chair,
    /// A closed box on the floor.
    Cabinet,
    /// An open frame with boards.
    Shelf,
    /// Base, pole and shade.
    Lamp,
}

impl DistractorKind {
    /// The snake_case name used in files and labels.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Chair => "chair",
            Self::Cabinet => "cabinet",
            Self::Shelf => "shelf",
            Self::Lamp => "lamp",
        }
    }
}

/// What an object in a scene is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// One of the six detector classes.
    Target(ObjectClass),
    /// Other furniture.
    Distractor(DistractorKind),
}

impl ObjectKind {
    /// The detector class, for targets.
    #[must_use]
    pub fn class(self) -> Option<ObjectClass> {
        match self {
            Self::Target(c) => Some(c),
            Self::Distractor(_) => None,
        }
    }

    /// The snake_case name used in files and labels.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Target(c) => c.name(),
            Self::Distractor(d) => d.name(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_follow_the_project_convention() {
        let names: Vec<&str> = ObjectClass::ALL.iter().map(|c| c.name()).collect();
        assert_eq!(
            names,
            ["couch", "potted_plant", "bed", "dining_table", "toilet", "tv"]
        );
        for (i, c) in ObjectClass::ALL.iter().enumerate() {
            assert_eq!(c.id(), i);
            assert_eq!(ObjectClass::from_id(i), Some(*c));
        }
        assert_eq!(ObjectClass::from_id(BACKGROUND_INDEX), None);
    }
}
