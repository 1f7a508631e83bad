// Records an episode's outcome and fills it into every CP created in the episode, as a
// new version of each; one transaction.
v = byId('episode', 'episode_id', d.id)
if (v == null) { return answer([error: 'not_found']) }
if (v.property('has_outcome').isPresent() && v.value('has_outcome')) { return answer([error: 'outcome']) }
setAll(v, d.episode)
// Each CP's new content and version are computed by the caller from the one it read (d.cps:
// id, version it read, the next version, content); a CP that changed since makes the caller
// retry.
for (c in d.cps) {
  def cp = findCp(c.id)
  if (cp == null) { continue }
  def cur = cp.value('version') as long
  if (cur != (c.version as long)) { return answer([error: 'moved']) }
  setAll(cp, [version: c.next_version as long, updated_us: d.updated_us as long, change_seq: bump(),
              content: c.content, time_elapsed: c.outcome.time_elapsed,
              ticks_lasted: c.outcome.ticks_lasted, remaining_rocks: c.outcome.remaining_rocks,
              victim_harm: c.outcome.victim_harm, success: c.outcome.success])
  relist(cp)
  audit(c.audit)
}
audit(d.audit)
answer([ok: true])
