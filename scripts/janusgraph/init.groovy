// Server start-up script (ScriptFileGremlinPlugin): the map it ends with becomes the global
// bindings of every script request.
def globals = [:]
globals << [g : graph.traversal()]
