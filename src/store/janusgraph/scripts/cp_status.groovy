// Sets a CP's status and reason, raising its version.
v = findCp(d.id)
if (v == null) { return answer([error: 'not_found']) }
cur = v.value('version') as long
was = v.value('status')
setAll(v, [status: d.status, status_reason: d.reason, version: cur + 1L,
           updated_us: d.updated_us as long, change_seq: bump()])
tally(was, d.status)
relist(v)
d.audit.before_version = cur
d.audit.after_version = cur + 1L
audit(d.audit)
answer(cpOut(v))
