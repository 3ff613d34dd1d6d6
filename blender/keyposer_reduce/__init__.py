"""keyposer inside Blender: reduce the action of the active armature to key poses, in place.

One operator, ``anim.keyposer_reduce`` (Dope Sheet, Graph Editor and Pose mode's Animation
menus, and F3 search): the dense action is kept, the keys go to a new action ``<name>.keys``
assigned to the armature, and the status bar and the redo panel say how many keys were kept and
the error Blender plays, in mm. ``reduce.py`` does the work; keyposer's ``io.blender_scene`` reads the rig (as
the command line reads FBX and glTF files), ``keys.py`` writes the keys.
"""

from __future__ import annotations

import bpy

from keyposer.io.blender_scene import RigError

from .reduce import LAST, Settings, reduce_action

_METHODS = ("near-optimal", "optimal", "uniform", "curve", "isodata", "kmeans")


class ANIM_OT_keyposer_reduce(bpy.types.Operator):
    """Reduce the armature's action to key poses with keyposer (a new action; the dense one is kept)"""

    bl_idname = "anim.keyposer_reduce"
    bl_label = "Reduce to Key Poses (keyposer)"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a plain set)

    count: bpy.props.IntProperty(
        name="Count", description="Exactly this many keys (0: not given)", default=0, min=0
    )
    ratio: bpy.props.FloatProperty(
        name="Ratio", description="This fraction of the frames (0: not given)", default=0.0, min=0.0, max=1.0
    )
    max_error: bpy.props.StringProperty(
        name="Max error",
        description="The fewest keys within every limit, as keyposer's --max-error: 5mm, 1%, joint:20mm, "
        "angle:3deg, slide:10mm, combinable with commas (empty: not given)",
        default="",
    )
    method: bpy.props.EnumProperty(
        name="Method", items=[(m, m, f"keyposer's {m} method") for m in _METHODS], default="near-optimal"
    )
    objective: bpy.props.EnumProperty(
        name="Objective",
        items=[("mean", "Mean", "Every frame's error"), ("worst", "Worst", "The worst frame's error")],
        default="mean",
    )
    contacts: bpy.props.BoolProperty(name="Keep feet planted", default=False)
    keep_selected: bpy.props.BoolProperty(
        name="Keep selected keys", description="Selected keys stay keys", default=False
    )
    frame_range: bpy.props.EnumProperty(
        name="Frames",
        items=[
            ("ACTION", "Action", "The action's frame range"),
            ("SCENE", "Scene", "The scene's frame range"),
            ("PREVIEW", "Preview", "The scene's preview range"),
        ],
        default="ACTION",
    )

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "ARMATURE" and obj.animation_data is not None

    def execute(self, context):
        settings = Settings(
            self.count or None, self.ratio or None, self.max_error.strip() or None, self.method, self.objective,
            self.contacts, self.keep_selected, self.frame_range,
        )  # fmt: skip
        try:
            outcome = reduce_action(context, settings)
        except RigError as e:
            self.report({"ERROR"}, f"keyposer: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, outcome.summary())
        return {"FINISHED"}

    def draw(self, context):
        layout = self.layout
        for name in (
            "count",
            "ratio",
            "max_error",
            "method",
            "objective",
            "contacts",
            "keep_selected",
            "frame_range",
        ):
            layout.prop(self, name)
        for outcome in LAST:
            for line in (outcome.summary(), *outcome.notes):
                layout.label(text=line)


def _menu(self, context):
    self.layout.operator(ANIM_OT_keyposer_reduce.bl_idname)


_MENUS = ("DOPESHEET_MT_key", "GRAPH_MT_key", "VIEW3D_MT_pose_animation")


def register():
    bpy.utils.register_class(ANIM_OT_keyposer_reduce)
    for name in _MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.append(_menu)


def unregister():
    for name in _MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.remove(_menu)
    bpy.utils.unregister_class(ANIM_OT_keyposer_reduce)
