// A filtered listing (oldest first, keyset cursor) or its count.
t = g.V().has('cp', 'ns', ns)
if (d.status != null) { t = t.has('status', d.status) }
if (d.participant != null) { t = t.has('participant', d.participant) }
if (d.round != null) { t = t.has('round', d.round as int) }
if (d.cp_num != null) { t = t.has('cp_num', d.cp_num as int) }
if (d.episode_id != null) { t = t.has('episode_id', d.episode_id) }
if (d.after_key != null) {
  k = d.after_key as long
  t = t.or(__.has('created_us', gt(k)), __.has('created_us', k).has('cp_id', gt(d.after_id)))
}
// As a `where`, not a `has`: JanusGraph cannot answer TextP from a composite index, and
// folded into the lookup it made the whole query a scan of every vertex in the graph, which
// under SERIALIZABLE range-locks everything (6 s at 69k vertices; writes timed out behind it).
if (d.text != null) { t = t.where(__.values('search_text').is(TextP.containing(d.text))) }
if (d.count) { return answer(t.count().next()) }
answer(t.order().by('created_us').by('cp_id').limit(d.limit as long).toList().collect { cpOut(it) })
