/* What the pimech pages share; prepended to each page's own script. */
const pimechView = {
  /* One row per [label, value] pair: the label a header cell, the value text. */
  fillTable: function (table, rows) {
    rows.forEach(function (row) {
      const tr = table.insertRow();
      const th = document.createElement("th");
      th.textContent = row[0];
      tr.appendChild(th);
      tr.insertCell().textContent = row[1];
    });
  },
};
