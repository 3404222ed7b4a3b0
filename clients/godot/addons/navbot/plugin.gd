tool
extends EditorPlugin
# Registers the NavBot node type in the editor's "Create Node" dialog.


func _enter_tree():
	add_custom_type("NavBot", "Node", preload("navbot.gd"), null)


func _exit_tree():
	remove_custom_type("NavBot")
