"""BOP 2024's datasets of several sensors: which sensor's files an evaluation reads, and the image
width that scales MSPD.

A classic BOP dataset holds one camera: per scene ``scene_gt.json``, ``scene_gt_info.json``,
``scene_camera.json`` and ``depth/``, and its image width in ``camera.json``. IPD, XYZ-IBD,
ITODD-MV and HOT3D hold several. bop_toolkit evaluates each on one sensor
(``dataset_params.get_split_params``: ``eval_sensor``, ``eval_modality``, ``im_size``), whose files
carry its name (``scene_gt_photoneo.json``, ``depth_photoneo/``), and HOT3D scene by scene on the
Quest 3's first grey camera or the Aria's RGB camera, whose modalities have files of their own
(``scene_gt_gray1.json``, ``scene_gt_rgb.json``). Their image widths are the toolkit's table's, not
a file's. The PBR training splits of XYZ-IBD and ITODD-MV are classic (the toolkit's ``split_type
== "pbr"``). A dataset is known by its folder's name, as ``BOP_PATH/<name>`` names it for the toolkit.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import PoseError


@dataclass(frozen=True)
class Sensor:
    """One sensor an evaluation reads: its name (in the depth folder's), the suffix of its scene
    files, its image width (pixels) and the scenes it took (``None``: every scene)."""

    name: str
    suffix: str
    width: int
    scenes: range | None = None


#: Per dataset, the sensors it is evaluated on (bop_toolkit's ``dataset_params``).
SENSORS: dict[str, tuple[Sensor, ...]] = {
    "ipd": (Sensor("photoneo", "photoneo", 2064),),
    "xyzibd": (Sensor("xyz", "xyz", 1440),),
    "itoddmv": (Sensor("3dlong", "3dlong", 1280),),
    # Quest 3: training scenes 0-1287, test scenes 1288-1848; Aria: training 1849-3364, test 3365-3831.
    "hot3d": (Sensor("quest3", "gray1", 1280, range(0, 1849)), Sensor("aria", "rgb", 1408, range(1849, 3832))),
}
#: Datasets whose PBR training split is in the classic layout.
CLASSIC_PBR = frozenset({"xyzibd", "itoddmv"})


@dataclass(frozen=True)
class SceneFiles:
    """Where one scene's evaluation files are, and the width MSPD scales with (``None``: the
    dataset's ``camera.json``)."""

    suffix: str = ""
    depth: str = "depth"
    width: float | None = None

    def name(self, stem: str) -> str:
        """The file of ``stem`` (``"scene_gt"``, ``"scene_gt_info"``, ``"scene_camera"``)."""
        return f"{stem}_{self.suffix}.json" if self.suffix else f"{stem}.json"


CLASSIC = SceneFiles()


def scene_files(dataset: str, split: str, scene: int) -> SceneFiles:
    """The files of ``scene`` of the split ``split`` of the dataset named ``dataset``."""
    sensors = SENSORS.get(dataset)
    if sensors is None or (split.endswith("_pbr") and dataset in CLASSIC_PBR):
        return CLASSIC
    for sensor in sensors:
        if sensor.scenes is None or scene in sensor.scenes:
            return SceneFiles(sensor.suffix, f"depth_{sensor.name}", float(sensor.width))
    raise PoseError(f"{dataset}/{split}/{scene:06d}", f"is none of the scenes of {dataset}'s sensors")
