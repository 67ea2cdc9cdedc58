"""The detector's class convention, the map's (``drivers/sim/src/class.rs``, ``ObjectClass``).

Class ids 0..5 are the map's class ids and the COCO ``category_id`` of every dataset here; a score vector has
the six classes in that order, then background (index :data:`BACKGROUND_INDEX`). Torchvision numbers
background 0 and class ``c`` as ``c + 1``: that conversion lives in ``model.py`` and nowhere else.
Every dataset build checks these names against the ids the simulator writes (``truth.jsonl``).
"""

CLASS_NAMES: tuple[str, ...] = ("couch", "potted_plant", "bed", "dining_table", "toilet", "tv")
NUM_CLASSES = len(CLASS_NAMES)
NUM_SCORES = NUM_CLASSES + 1
BACKGROUND_INDEX = NUM_CLASSES


def categories() -> list[dict]:
    """The COCO ``categories`` list: id = the map's class id."""
    return [{"id": i, "name": name, "supercategory": "object"} for i, name in enumerate(CLASS_NAMES)]
