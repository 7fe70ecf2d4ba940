"""procbake for Blender: refine the image of an Image Texture node through a procbaked
server, then swap in the refined bake or build a node tree that rebuilds it at render time.

Threads: every HTTP call runs on one worker thread (jobs.Worker); results come back through
a queue and are applied on the main thread by drain(), which a bpy.app.timers timer calls
(in background mode timers do not fire: call drain() yourself). bpy is never touched from
the worker."""

bl_info = {
    "name": "procbake",
    "author": "procbake",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Shader Editor > Sidebar > procbake",
    "description": "Refine textures with procedural functions through a procbaked server",
    "category": "Material",
}

import bpy  # noqa: E402

from . import jobs, ui  # noqa: E402


class ProcbakePreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    server_url: bpy.props.StringProperty(name="Server URL", default="http://127.0.0.1:8080")
    token: bpy.props.StringProperty(name="Token", default="", subtype="PASSWORD",
                                    description="Bearer token (the tenant's line in procbaked's token file)")
    download_dir: bpy.props.StringProperty(
        name="Folder for unsaved files", default="", subtype="DIR_PATH",
        description="Where results go while the .blend is unsaved (empty: ~/procbake). A saved .blend keeps "
                    "them in procbake/ beside it, one sub-folder per bake (image name and job id)")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "server_url")
        col.prop(self, "token")
        col.prop(self, "download_dir")


def prefs(context=None):
    context = context or bpy.context
    return context.preferences.addons[__package__].preferences


def drain():
    """Applies finished work on the main thread. Returns seconds until the next call."""
    return jobs.drain()


def register():
    bpy.utils.register_class(ProcbakePreferences)
    ui.register()
    jobs.start_timer()


def unregister():
    jobs.stop()
    ui.unregister()
    bpy.utils.unregister_class(ProcbakePreferences)
