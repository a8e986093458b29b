/**
 * The state of one drag-to-rank board: a pool of items and a row of slots.
 *
 * Slots are indexed left to right; slot 0 is the leftmost and holds the
 * LOWEST-ranked item, the last slot the HIGHEST (the paper's layout). What
 * the participant reads is the export's rank (1 = most preferred, so the
 * rightmost slot is rank 1; `rankOfSlot`), and the wire format lists the
 * ranking most preferred first: `rankingMostPreferredFirst` is the only place
 * that flips the slot order.
 *
 * Every function is pure and returns a new state, so the screens can keep
 * the board in React state and the tests can check each move exactly.
 */

export interface BoardState {
  /** Item ids in the order they were offered (the pool shows them in this order). */
  readonly items: readonly string[];
  /** One entry per slot, left to right; null while empty. */
  readonly slots: readonly (string | null)[];
}

export class BoardError extends Error {
  override name = "BoardError";
}

export function newBoard(items: readonly string[], slotCount: number = items.length): BoardState {
  if (new Set(items).size !== items.length) {
    throw new BoardError(`board items must be distinct, got ${items.join(", ")}`);
  }
  if (!Number.isInteger(slotCount) || slotCount < 1 || slotCount > items.length) {
    throw new BoardError(`slot count must be between 1 and ${items.length}, got ${slotCount}`);
  }
  return { items: [...items], slots: Array.from({ length: slotCount }, () => null) };
}

function checkItem(state: BoardState, itemId: string): void {
  if (!state.items.includes(itemId)) {
    throw new BoardError(`unknown item ${itemId}`);
  }
}

function checkSlot(state: BoardState, slot: number): void {
  if (!Number.isInteger(slot) || slot < 0 || slot >= state.slots.length) {
    throw new BoardError(`slot ${slot} is outside 0..${state.slots.length - 1}`);
  }
}

/** Index of the slot holding the item, or -1 while it is in the pool. */
export function slotOf(state: BoardState, itemId: string): number {
  return state.slots.indexOf(itemId);
}

/** Items not in any slot, in their original order. */
export function pool(state: BoardState): string[] {
  return state.items.filter((id) => !state.slots.includes(id));
}

/**
 * Put an item into a slot. An item already in that slot is swapped into the
 * mover's old slot, or back to the pool when the mover came from the pool,
 * so a drop never loses an item.
 */
export function place(state: BoardState, itemId: string, slot: number): BoardState {
  checkItem(state, itemId);
  checkSlot(state, slot);
  const from = slotOf(state, itemId);
  if (from === slot) return state;
  const slots = [...state.slots];
  const occupant = slots[slot];
  slots[slot] = itemId;
  if (from >= 0) slots[from] = occupant ?? null;
  return { ...state, slots };
}

/** Return an item to the pool (a no-op when it is already there). */
export function unplace(state: BoardState, itemId: string): BoardState {
  checkItem(state, itemId);
  const from = slotOf(state, itemId);
  if (from < 0) return state;
  const slots = [...state.slots];
  slots[from] = null;
  return { ...state, slots };
}

/**
 * Keyboard nudge: move a placed item one slot left (-1) or right (+1),
 * swapping with its neighbour; an item in the pool enters at the leftmost
 * empty slot on "right" and the rightmost empty slot on "left".
 */
export function nudge(state: BoardState, itemId: string, direction: -1 | 1): BoardState {
  checkItem(state, itemId);
  const from = slotOf(state, itemId);
  if (from < 0) {
    const empties = state.slots.flatMap((s, i) => (s === null ? [i] : []));
    if (empties.length === 0) return state;
    const target = direction === 1 ? empties[0] : empties[empties.length - 1];
    return place(state, itemId, target as number);
  }
  const to = from + direction;
  if (to < 0 || to >= state.slots.length) return state;
  return place(state, itemId, to);
}

export function reset(state: BoardState): BoardState {
  return { ...state, slots: state.slots.map(() => null) };
}

export function isComplete(state: BoardState): boolean {
  return state.slots.every((s) => s !== null);
}

export function filledCount(state: BoardState): number {
  return state.slots.filter((s) => s !== null).length;
}

/** The ranking as the API wants it: item ids, most preferred (rightmost) first. */
export function rankingMostPreferredFirst(state: BoardState): string[] {
  if (!isComplete(state)) {
    throw new BoardError(
      `the ranking is incomplete: ${filledCount(state)} of ${state.slots.length} slots filled`,
    );
  }
  return [...state.slots].reverse() as string[];
}

/**
 * Rebuild a board from a saved arrangement (a draft kept across reloads).
 * Anything that no longer fits the current items is dropped rather than
 * trusted, so a stale draft can never put a foreign id on the board.
 */
export function restore(items: readonly string[], saved: readonly (string | null)[]): BoardState {
  let state = newBoard(items);
  if (saved.length !== state.slots.length) return state;
  saved.forEach((id, slot) => {
    if (id !== null && items.includes(id) && slotOf(state, id) < 0) {
      state = place(state, id, slot);
    }
  });
  return state;
}

/**
 * The rank a slot stands for, in the export's convention: 1 = most preferred.
 * The rightmost slot is rank 1, the leftmost rank k (the paper's layout, read
 * with the same numbers as rankings.csv and block_rankings.csv).
 */
export function rankOfSlot(slot: number, slotCount: number): number {
  return slotCount - slot;
}

/** The slot (left to right index) of a rank, 1 = most preferred; -1 outside 1..k. */
export function slotOfRank(rank: number, slotCount: number): number {
  return Number.isInteger(rank) && rank >= 1 && rank <= slotCount ? slotCount - rank : -1;
}

/** Human label of a slot: "Rank 1 · most preferred" (rightmost) ... "Rank k · least preferred". */
export function slotLabel(slot: number, slotCount: number): string {
  const rank = rankOfSlot(slot, slotCount);
  if (slotCount === 1) return `Rank ${rank}`;
  if (rank === 1) return `Rank 1 · most preferred`;
  if (rank === slotCount) return `Rank ${rank} · least preferred`;
  return `Rank ${rank}`;
}

/**
 * Where keyboard focus goes after `itemId` was put into a slot from the
 * unranked pool: the next unranked item after it in the offered order
 * (wrapping around), so a ranking by keyboard needs no Tab between boxes;
 * null when every item is placed (the caller moves on to Submit). A move
 * within the slots keeps focus on the moved item (the caller's default).
 */
export function nextUnranked(before: BoardState, after: BoardState, itemId: string): string | null {
  if (slotOf(before, itemId) >= 0 || slotOf(after, itemId) < 0) return itemId;
  const left = pool(after);
  if (left.length === 0) return null;
  const start = after.items.indexOf(itemId);
  for (let step = 1; step <= after.items.length; step += 1) {
    const candidate = after.items[(start + step) % after.items.length] as string;
    if (left.includes(candidate)) return candidate;
  }
  return null;
}
