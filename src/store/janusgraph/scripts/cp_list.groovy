// A filtered listing (oldest first, keyset cursor) or its count, walked along the `listed`
// edges of the robot (or of the participant asked for), whose indexes hold the order and the
// status: a page reads its own edges, plus those a filter the index lacks (round, episode,
// text) skips. Before, the query on the cp vertices read and sorted every CP of the
// namespace for each page.
// The filters the edges do not answer, checked on each CP the walk reaches.
checks = []
if (d.round != null) { checks << { cp -> cp.property('round').orElse(null) == (d.round as int) } }
if (d.episode_id != null) { checks << { cp -> cp.property('episode_id').orElse(null) == d.episode_id } }
if (d.text != null) { checks << { cp -> cp.value('search_text').contains(d.text) } }
// (A CP without properties is one being deleted under the walk, on Cassandra: skipped.)
keep = { cp -> cp.property('cp_id').isPresent() && checks.every { it(cp) } }
// One cp_num is at most one CP: the unique index finds it, and the other filters and the
// cursor are checked on it.
if (d.cp_num != null) {
  def cp = g.V().has('cp', 'ns', ns).has('cp_num', d.cp_num as int).tryNext().orElse(null)
  def fits = cp != null && keep(cp) &&
    (d.status == null || cp.value('status') == d.status) &&
    (d.participant == null || cp.property('participant').orElse(null) == d.participant) &&
    (d.after_key == null || cp.value('created_us') > (d.after_key as long) ||
      (cp.value('created_us') == (d.after_key as long) && cp.value('cp_id') > d.after_id))
  if (d.count) { return answer(fits ? 1 : 0) }
  return answer(fits && (d.limit as int) > 0 ? [cpOut(cp)] : [])
}
// A whole namespace's count, of one status or all, is on its counter.
if (d.count && checks.isEmpty() && d.participant == null) {
  findCounter()
  if (counterVertex != null && counterVertex.property('counted').isPresent()) {
    return answer(d.status == null ? COUNT_KEYS.keySet().sum { countOf(it) } : countOf(d.status))
  }
}
anchor = d.participant == null ?
  g.V().has('robot', 'ns', ns).tryNext().orElse(null) :
  g.V().has('participant', 'ns', ns).has('name', d.participant).tryNext().orElse(null)
if (anchor == null) { return answer(d.count ? 0 : []) }
edges = {
  def t = g.V(anchor).outE('listed')
  d.status == null ? t : t.has('status', d.status)
}
if (d.count) {
  if (checks.isEmpty()) { return answer(edges().count().next()) }
  return answer(edges().inV().toList().count { keep(it) })
}
limit = d.limit as int
// Up to n edges after (key, id) in listing order: the rest of the cursor's instant, then
// the later ones. A condition on the index's leading keys reads the edges in the index's
// order; an `order()` step would not be folded into the query (JanusGraph 1.1) and sorted
// every edge in memory: 2 s a page at 100,000 CPs.
after = { Long key, String id, int n ->
  def page = []
  if (key != null) {
    page.addAll(edges().has('created_us', key).has('cp_id', gt(id)).limit(n).toList())
    if (page.size() >= n) { return page }
  }
  page.addAll(edges().has('created_us', key == null ? gte(Long.MIN_VALUE) : gt(key)).limit(n - page.size()).toList())
  page
}
// Without checks a page is exactly the next `limit` edges; with them the walk goes on in
// steps until it has `limit` CPs or the edges end.
step = checks.isEmpty() ? limit : Math.max(limit, 500)
found = []
// (not `key` and `id`: those are Gremlin's T.key and T.id in a script)
afterKey = d.after_key == null ? null : d.after_key as long
afterId = d.after_id
while (found.size() < limit) {
  def page = after(afterKey, afterId, step)
  for (e in page) {
    def cp = e.inVertex()
    if (keep(cp)) {
      found << cp
      if (found.size() == limit) { break }
    }
  }
  if (page.size() < step) { break }
  afterKey = page.last().value('created_us')
  afterId = page.last().value('cp_id')
}
answer(found.collect { cpOut(it) })
