// Replaces a CP's content when it is still the version the caller read (d.expected) and
// keeps the cp_num the caller sends; otherwise answers what it found, and the caller gives
// the verdict (store/shared/rules.rs). d.props carries the new version, d.audit both.
v = findCp(d.id)
if (v == null) { return answer([error: 'not_found']) }
cur = v.value('version') as long
stored = v.property('cp_num').isPresent() ? v.value('cp_num') : null
if (cur != (d.expected as long) || stored != d.cp_num) {
  return answer([error: 'moved', current: cur, cp_num: stored])
}
d.props.change_seq = bump()
setAll(v, d.props)
dropGraph(v)
writeGraph(v, d.graph)
relist(v)
audit(d.audit)
answer(cpOut(v))
