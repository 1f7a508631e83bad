// One episode by id (d.id), or every finished episode with a condition (d.finished).
EP_KEYS = ['episode_id', 'participant', 'round', 'condition', 'source', 'preload',
           'preload_source', 'selection_id', 'created_us', 'has_outcome', 'outcome_us',
           'time_elapsed', 'remaining_rocks', 'victim_harm', 'success', 'opened_by'] as String[]
epOut = { v ->
  def m = [:]
  v.properties(EP_KEYS).each { m[it.key()] = it.value() }
  m
}
if (d.id != null) {
  v = byId('episode', 'episode_id', d.id)
  return answer(v == null ? [] : [epOut(v)])
}
answer(g.V().has('episode', 'ns', ns).has('has_outcome', true).has('condition')
  .order().by('condition').by('round').by('created_us').by('episode_id')
  .toList().collect { epOut(it) })
