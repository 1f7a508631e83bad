// Replaces a CP's content when its version is d.expected; answers the CP as now stored.
v = findCp(d.id)
if (v == null) { return answer([error: 'not_found']) }
cur = v.value('version') as long
if (cur != (d.expected as long)) { return answer([error: 'version', current: cur]) }
stored = v.property('cp_num').isPresent() ? v.value('cp_num') : null
if (stored != d.cp_num) { return answer([error: 'cp_num']) }
d.props.version = cur + 1L
d.props.change_seq = bump()
setAll(v, d.props)
dropGraph(v)
writeGraph(v, d.graph)
d.audit.before_version = cur
d.audit.after_version = cur + 1L
audit(d.audit)
answer(cpOut(v))
