// Sortable tables of the tssr report: a click on a header of a `table.sortable` sorts its body by that
// column (numbers by their `data-v`, missing values last), a second click reverses. The per-mesh
// table (`data-orders="case-list"`) also puts the case sections below in the table's order.
(function () {
  'use strict';
  function key(td) {
    if (!td) return null;
    var v = td.getAttribute('data-v');
    if (v === null) return td.textContent.trim().toLowerCase();
    if (v === '') return null;
    var x = Number(v);
    return isNaN(x) ? v : x;
  }
  function compare(a, b) {
    if (a === null || b === null) return a === b ? 0 : a === null ? 1 : -1;
    if (typeof a === 'number' && typeof b === 'number') return a - b;
    return String(a) < String(b) ? -1 : String(a) > String(b) ? 1 : 0;
  }
  function sortBy(table, th, col) {
    var asc = th.getAttribute('aria-sort') !== 'ascending';
    var heads = table.tHead.rows[0].cells;
    for (var i = 0; i < heads.length; i++) heads[i].removeAttribute('aria-sort');
    th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows).map(function (r, i) { return { r: r, k: key(r.cells[col]), i: i }; });
    rows.sort(function (a, b) {
      // Missing values stay last both ways; ties keep their order.
      if (a.k === null || b.k === null) return compare(a.k, b.k) || a.i - b.i;
      return (asc ? compare(a.k, b.k) : compare(b.k, a.k)) || a.i - b.i;
    });
    rows.forEach(function (x) { body.appendChild(x.r); });
    var list = document.getElementById(table.getAttribute('data-orders') || '');
    if (list) {
      rows.forEach(function (x) {
        var s = document.getElementById(x.r.getAttribute('data-case') || '');
        if (s && s.parentNode === list) list.appendChild(s);
      });
    }
  }
  document.querySelectorAll('table.sortable').forEach(function (table) {
    if (!table.tHead || !table.tBodies.length) return;
    var heads = table.tHead.rows[0].cells;
    Array.prototype.forEach.call(heads, function (th, col) {
      th.classList.add('sortable');
      th.setAttribute('title', (th.getAttribute('title') ? th.getAttribute('title') + ' — ' : '') + 'click to sort');
      th.addEventListener('click', function () { sortBy(table, th, col); });
    });
  });
  // `#sort=N` (or `#sort=N-desc`) in the URL sorts the per-mesh table by its column N (from 0) on load.
  var m = /(?:^#|&)sort=(\d+)(-desc)?(?:&|$)/.exec(location.hash);
  var table = document.getElementById('mesh-table');
  if (m && table && table.tHead) {
    var th = table.tHead.rows[0].cells[Number(m[1])];
    if (th) {
      sortBy(table, th, Number(m[1]));
      if (m[2]) sortBy(table, th, Number(m[1]));
    }
  }
  document.documentElement.setAttribute('data-sort', 'ready');
})();
