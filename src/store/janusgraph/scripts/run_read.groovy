// Runs newest first: one by id (d.id), the unfinished ones (d.unfinished), the newest
// succeeded one (d.succeeded), or a page (d.limit, after d.after_key/d.after_id).
t = g.V().has('training_run', 'ns', ns)
if (d.id != null) { t = g.V().has('training_run', 'run_id', d.id).filter { it.get().value('ns') == ns } }
if (d.unfinished) { t = t.has('status', within('queued', 'running')) }
if (d.succeeded) { t = t.has('status', 'succeeded') }
if (d.after_key != null) {
  k = d.after_key as long
  t = t.or(__.has('created_us', lt(k)), __.has('created_us', k).has('run_id', lt(d.after_id)))
}
t = t.order().by('created_us', desc).by('run_id', desc)
if (d.limit != null) { t = t.limit(d.limit as long) }
answer(t.toList().collect { [created_us: it.value('created_us'), run_id: it.value('run_id'), doc: it.value('doc')] })
